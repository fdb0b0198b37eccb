"""The units' field terms: where a term acts (``where``: x_of, dy) and the one-lip terms (own_lip)."""

import numpy as np

from facebones import units as U


def _face_points(r):
    face = np.flatnonzero(r.facial_group >= 0)
    return r.frame.to_frame(r.V[face])


def test_one_lip_terms_stay_on_their_lip(ict_rig):
    """A one-lip muscle's term (``own_lip``) moves its own lip only: AU16's depressor term the lower
    lip, an upper-lip term the upper; past the fade across the slit the other lip is still, while the
    same terms without ``own_lip`` reach it."""
    r = ict_rig
    P = _face_points(r)
    anchors, h, _ = U.face_anchors(r)
    slit = 0.5 * (anchors["lip_upper"][1] + anchors["lip_lower"][1])
    near = np.abs(P[:, 0]) < anchors["corner"][0]  # across the mouth's width
    (lower,) = U.AU_FIELDS["16"]
    upper = ("lip_upper", "LR", 0.03, (0.3, 1, -0.2), {"x_of": ("corner", 0.35), "own_lip": 0.005})
    for term, other in ((lower, P[:, 1] > slit), (upper, P[:, 1] < slit)):
        w = term[4]["own_lip"] * h
        far = near & (np.abs(P[:, 1] - slit) > w) & other
        mine = near & (np.abs(P[:, 1] - slit) > w) & ~other
        free = term[:4] + ({k: v for k, v in term[4].items() if k != "own_lip"},)
        old = U.AU_FIELDS["16"]
        try:
            U.AU_FIELDS["16"] = [term]
            d = np.linalg.norm(U.au_field(r, {"16": 1.0}, P), axis=1)
            U.AU_FIELDS["16"] = [free]
            d_free = np.linalg.norm(U.au_field(r, {"16": 1.0}, P), axis=1)
        finally:
            U.AU_FIELDS["16"] = old
        assert far.sum() > 10 and d[mine].max() > 0, term[0]
        assert d[far].max() == 0.0, term[0]
        assert d_free[far].max() > 0.1 * d_free.max(), term[0]  # the Gaussian alone crosses the lips


def test_a_term_acts_where_its_where_puts_it(ict_rig):
    """``x_of`` and ``dy`` move a term's centre: the field's peak sits at the moved point."""
    r = ict_rig
    anchors, h, sigma = U.face_anchors(r)
    where = {"x_of": ("corner", 0.5), "dy": -0.03}
    ax, ay = U.term_point(anchors, h, "cheek", where)
    assert np.isclose(ax, 0.5 * anchors["corner"][0]) and np.isclose(ay, anchors["cheek"][1] - 0.03 * h)
    xs = np.linspace(0.05, 2.0, 80) * anchors["corner"][0]
    ys = ay + np.linspace(-2, 2, 81) * sigma
    X, Y = np.meshgrid(xs, ys)
    P = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    old = U.AU_FIELDS["6"]
    U.AU_FIELDS["6"] = [("cheek", "LR", 0.025, (0, 1, 0), where)]
    try:
        d = np.linalg.norm(U.au_field(r, {"6": 1.0}, P), axis=1)
    finally:
        U.AU_FIELDS["6"] = old
    peak = P[d.argmax()]
    assert abs(peak[0] - ax) <= xs[1] - xs[0] and abs(peak[1] - ay) <= ys[1] - ys[0]


def test_the_brow_taper_holds_the_lids_only(ict_rig):
    """The brow units fade toward the eye line over the lids (the levator holds the lid margin),
    not at the nasal root between the eyes, where there is no lid: there AU1 lifts the skin as its
    Gaussian says, while over the lid, at the same height, it is tapered."""
    r = ict_rig
    anchors, _, sigma = U.face_anchors(r)
    ex = sigma / U.SIGMA
    y_eye = float(r.landmarks["eye_height"])
    ay = anchors["brow_inner"][1]
    ys = y_eye + np.linspace(0.2, 0.4, 5) * (ay - y_eye)  # between the eye line and the brow
    xs = np.r_[np.linspace(-0.1, 0.1, 4), np.linspace(0.8, 1.2, 5), -np.linspace(0.8, 1.2, 5)] * ex
    X, Y = np.meshgrid(xs, ys)
    P = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    tapered = U.au_field(r, {"1": 1.0}, P)[:, 1]
    free = U.au_field(r, {"1": 1.0}, P, skin=False)[:, 1]  # the same terms with no taper
    root = np.abs(P[:, 0]) <= 0.1 * ex
    lid = ~root
    assert (free > 0).all()
    assert (tapered[root] / free[root]).min() >= 0.9
    assert (tapered[lid] / free[lid]).max() <= 0.36  # the smoothstep at 0.4 of the way to the brow


def test_the_lower_lip_follows_the_jaw_out_to_the_corners():
    """Rocketbox's mouth slit ends at the commissures the detector measured (``mouth_slit_curve``
    keeps to the chord from the mid-line's slit to them); walking the profile freely it drifted
    16 mm down the groove under the lower lip toward the corners, and the lower lip's outer half
    took the upper lip's bones. Checked against the artist's own jaw: every visible lower-lip vertex
    its ``jawOpen`` carries with the chin (80 % of the chin's motion or more) takes most of its
    weight from our jaw's side."""
    from conftest import corpus_file

    from facebones.constants import WELD_TOL
    from facebones.face.landmarks import SLIT_BIN, local_faces, mouth_slit_curve
    from facebones.io import load_mesh
    from facebones.limits import visible_skin
    from facebones.pipeline import rig
    from facebones.topology import weld
    from facebones.weights import dense_from_top, lower_bones

    obj = corpus_file("rocketbox-female-adult-01/head.obj")
    arkit = np.load(corpus_file("rocketbox-female-adult-01/arkit.npz"))
    m = load_mesh(obj)
    r = rig(m.V, m.parts)
    f = r.face.features
    anchors, h, _ = U.face_anchors(r)
    rep, Uw = weld(r.frame.to_frame(np.asarray(r.V, float)), WELD_TOL * r.frame.size)
    xs, ys = mouth_slit_curve(Uw[f.fit_idx], f, local_faces(rep[m.F], f.fit_idx, len(Uw)))
    D = float(f.nose[1] - f.y_chin)
    assert np.abs(ys[-1] - anchors["corner"][1]) <= 2 * SLIT_BIN * D
    names = [str(n) for n in arkit["names"]]
    move = np.linalg.norm(arkit["deltas"][names.index("jawOpen")], axis=1)
    share = move / np.percentile(move, 99)
    P = r.frame.to_frame(r.V)
    slit = 0.5 * (anchors["lip_upper"][1] + anchors["lip_lower"][1])
    lip = (
        visible_skin(r)
        & (r.facial_group >= 0)
        & (np.abs(P[:, 0]) < 0.8 * anchors["corner"][0])
        & (P[:, 1] < slit - 0.01 * h)
        & (P[:, 1] > anchors["lip_lower"][1] - 0.03 * h)
        & (share > 0.8)
    )
    W = dense_from_top(r.joints, r.weights, len(r.joint_names))
    jaw_side = W[:, lower_bones(r.skeleton)].sum(1)
    assert lip.sum() >= 20
    assert jaw_side[lip].min() > 0.5, np.round(P[lip][jaw_side[lip] <= 0.5] / h, 3)


def test_each_stress_cap_binds_and_the_rest_take_the_artists_median():
    """A cap sits below its unit's artists' median (else it costs nothing and says nothing), the
    gain in force is the cap there, and every other skin unit takes the median."""
    free = set(U.AUS) - set(U.STRESS_CAP) - set(U.GEOMETRIC_AUS) - set(U.JAW_AUS)
    for au, cap in U.STRESS_CAP.items():
        assert cap < U.artist_gain(U.ARTIST_GAINS[au]), au
        assert U.AU_GAIN[au] == cap, au
    for au in free:
        assert U.AU_GAIN[au] == round(U.artist_gain(U.ARTIST_GAINS[au]), 3), au


def test_the_lip_caps_keep_the_lips_apart(ict_rig):
    """AU17 and AU23 alone at the artists' median cross ICT's lips (``limits.lips_cross``); at their
    cap they do not: the reason for the caps (RESULTS_units.md, "Stress caps")."""
    from facebones.limits import lips_cross

    r = ict_rig
    for au in ("17", "23"):
        crossed = {}
        for gain in (U.STRESS_CAP[au], U.artist_gain(U.ARTIST_GAINS[au])):
            old = U.AU_GAIN[au]
            try:
                U.AU_GAIN[au] = gain
                rot, tr = U.pose_arrays(r, {au: 1.0})
            finally:
                U.AU_GAIN[au] = old
            crossed[gain] = lips_cross(r, r.V + U.pose_displacement(r, rot, tr))
        assert list(crossed.values()) == [False, True], (au, crossed)
