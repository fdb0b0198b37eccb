"""Defaults and named tolerances, shared by the API and the CLI (one place for every number)."""

# --- grouping (paper Sec. 3.1) ---
DEPTH_GROUPS = 3  # face mask / middle / back
MIDDLE_GROUPS = 2  # upper / lower

# --- facial bones (paper Sec. 3.2) ---
DENSITIES = {"sparse": 20, "dense": 40}
DEFAULT_DENSITY = "sparse"
DEFAULT_SEED = 0
KMEANS_RUNS = 8  # several runs, lowest squared error kept
KMEANS_MAX_ITER = 300
KMEANS_MAX_POINTS = 20000  # larger face masks: runs on a subsample, the best refined on all
KMEANS_TOL = 1e-4  # Lloyd stops when at most this share of the vertices changed group
MOBILITY_GAIN = 4.0  # extra k-means weight near lips, lids and brows (0 = the paper's k-means)

# --- eyes ---
#: Eye rotation at full weight of an eye-look shape (degrees): the span of everyday gaze shifts
#: before the head joins in (about ±25-30°; the oculomotor range is ±45-50°). The ARKit eye-look
#: poses (facebones.arkit) and the eye bones' limits (facebones.limits) read it here; facebones.face.eyes
#: re-exports it.
EYE_LOOK_DEG = {"Up": 25.0, "Down": 30.0, "In": 30.0, "Out": 30.0}

# --- visemes ---
DEFAULT_VISEMES = False  # rig(..., visemes=), rig --visemes: off unless asked (the ARKit transfer: ~1 s)

# --- skinning ---
MAX_INFLUENCES = 4  # engines take 4 influences

# --- tolerances ---
WEIGHT_CLIP = 1e-6  # weights below this are dropped before renormalising
SIDE_TOL = 0.02  # |x| / head width below which a joint is on the mid-plane (_M)
WELD_TOL = 1e-6  # relative to the head size: positions closer than this are one surface point
DEFAULT_SMOOTH = 0.0  # retarget: seconds of Gaussian smoothing of the capture weights (0: as recorded)
DEFAULT_SPEECH_CLIP = "speech"  # speak: the clip's name when none is given
#: speak: frames per second (Oculus Lipsync and most viseme tools sample at 30; finer than any phone)
DEFAULT_SPEECH_FPS = 30.0
#: rig: let the face tracker read the emotion clips (facebones.face.tracker; the CLI's --read default)
READ_EXPRESSIONS = True
