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
