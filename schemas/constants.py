"""Every number from the domain spec (shared/spec/ROBOT.md), in one place.

Units are SI (metres, kilograms, radians, seconds, newton metres) unless the name says
otherwise. Other modules import these names; they never restate the numbers.
"""

from __future__ import annotations

import math

# --- Configuration code (spec 1) -------------------------------------------------------
NUM_LEGS = 4
CODE_LENGTH = 16  # four groups (face, c1, c2, c3)
NUM_FACES = 20
NUM_JOINT_CODES = 12  # 30-degree steps
JOINT_CODE_STEP_RAD = math.pi / 6
MOUNT_ROTATION_OFFSET = 3  # applied mount angle is ((c1 + 3) mod 12) * 30 deg
RIGHT_FACES = (6, 7, 10, 11, 15, 16)  # faces allowed for legs 1 and 2
FACE_MIRROR = {6: 9, 7: 8, 10: 14, 11: 13, 15: 19, 16: 18}
SAGITTAL_FACES = (0, 5, 12, 17)
NUM_LEG_CLASSES = 30  # ordered pairs of distinct right faces
NUM_LEG_CLASSES_UNORDERED = 15
NUM_JOINT_HEADS = 6
MAX_JOINT_DISTANCE = 6  # circular distance on 12 codes

# --- Geometry (spec 2.1, 2.2) ----------------------------------------------------------
LAYER_ALPHA_DEG = (37.38, 79.19, 100.81, 142.62)  # tilt of a face normal from +z, per layer
LAYER_GAMMA_OFFSET_DEG = (0.0, 0.0, 36.0, 36.0)
FACE_GAMMA_STEP_DEG = 72.0
FACES_PER_LAYER = 5
BODY_INRADIUS_M = 0.08940753778625156
BODY_VERTEX_CUT_RADIUS_M = 0.1023
JOINT1_OFFSET_M = 0.04  # along the face normal, mount -> joint 1
JOINT1_ROTATION = ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0))  # rows of R1
MODULE_LENGTH_M = 0.0816  # joint 1 -> joint 2 and joint 2 -> joint 3, along x
FOOT_OFFSET_M = (0.0612, -0.13431, 0.0)  # in the leg link frame
FOOT_RADIUS_M = 0.013  # our rounded contact; the CAD foot is not in the spec

# --- Bodies (spec 2.3): mass kg, COM m, inertia kg m^2, extents m (min, max) per axis ----
BODY_MASS_KG = 0.4228
BODY_INERTIA = (2.375e-3, 2.375e-3, 2.375e-3, 0.0, 0.0, 0.0)  # ixx iyy izz ixy ixz iyz
MOUNT_MASS_KG = 0.076173
MOUNT_COM_M = (0.0, 0.0, 0.028508)
MOUNT_INERTIA = (3.054e-5, 2.1077e-5, 2.1165e-5, 0.0, 0.0, 0.0)
MOUNT_EXTENT_M = ((-0.016, 0.016), (-0.027, 0.027), (0.0, 0.055))
MODULE_MASS_KG = 0.10689
MODULE_COM_M = (0.060018, 0.0, 0.0)
MODULE_INERTIA = (3.27e-5, 9.0e-5, 7.9e-5, 0.0, 0.0, 0.0)
MODULE_EXTENT_M = ((-0.01, 0.10), (-0.016, 0.030), (-0.032, 0.032))
LEG_MASS_KG = 0.12059
LEG_COM_M = (0.051733, -0.042281, 0.0)
LEG_INERTIA = (2.5425e-4, 5.0194e-5, 2.7482e-4, 4.8319e-5, 0.0, 0.0)
LEG_EXTENT_M = ((-0.01, 0.077), (-0.147, 0.016), (-0.032, 0.032))
LEG_BAR_WIDTH_M = 0.032  # our L-shape: the width of each of its two bars
TOTAL_MASS_KG = 2.065

# --- Simulation (spec 3) ---------------------------------------------------------------
GRAVITY_M_S2 = (0.0, 0.0, -10.0)
TIME_STEP_S = 1.0 / 240.0
SOLVER_ITERATIONS = 50
LATERAL_FRICTION = 0.99  # ground plane and the four feet
START_POSITION_M = (0.0, 0.0, 0.3)
MOTOR_FORCE_NM = 1.8
MOTOR_MAX_VELOCITY_RAD_S = 1.5
TARGET_SCALE_RAD = math.pi / 3  # normalised target 1.0 maps to this angle
PHYSICS_STEPS_PER_SUBSTEP = 30
SUBSTEPS_PER_STEP = 16  # one gait cycle; tau in the sine gait

# --- Rest posture filter (spec 3.1) ----------------------------------------------------
UPRIGHT_LIMIT_RAD = 0.4  # |roll|, |pitch| after settling

# --- Motor babbling (spec 3.2) ---------------------------------------------------------
DEFAULT_TRIALS = 10
DEFAULT_STEPS = 10
FALL_LIMIT_RAD = math.pi / 6  # |roll| or |pitch| that aborts a trial
MAX_ABORTED_TRIALS = 3
GAIT_PARAMETER_RANGES = (  # (low, high) for p0..p9; amplitudes normalised, phases in rad
    (-0.08973, 0.54083),
    (-0.67431, -0.13008),
    (-0.87006, 2.05589),
    (0.23236, 1.34206),
    (-2.59870, -1.78762),
    (1.02979, 2.10983),
    (-0.98953, -0.43803),
    (0.02936, 0.76932),
    (0.38635, 0.82412),
    (-0.23253, 0.62856),
)

# --- Model input (spec 4) --------------------------------------------------------------
NUM_FEATURES = 30
NUM_JOINTS = 12

# --- Training (spec 5) -----------------------------------------------------------------
LEG_LOSS_WEIGHT = 0.75  # lambda
LEARNING_RATE = 3e-4
WEIGHT_DECAY = 1e-5
DROPOUT = 0.3
BATCH_SIZE = 128
TRAIN_FRACTION = 0.8
VALIDATION_FRACTION = 0.1  # [decision] of the training robots, held back for early stopping
LSTM_GRADIENT_CLIP = 1.0  # max gradient norm, models with an LSTM only
PAPER_EPOCHS = 800

# --- Architecture of the release (spec 5) ----------------------------------------------
CONV_KERNELS = (8, 5, 3)
CONV_WIDTH_FACTORS = (1, 2, 1)  # widths H, 2H, H
SE_REDUCTION = 16
LSTM_LAYERS = 2
RELEASE_WIDTH = 512  # H of the authors' release

# --- Published results (spec 6; per head from the paper's Table I) ----------------------
PAPER_TRAIN_ROBOTS = 160_092
PAPER_TEST_ROBOTS = 40_023
PAPER_LEG_ACC = {"OM": 0.96}
PAPER_JNT_ACC = {  # Jnt 1..6
    "OM": (0.749, 0.743, 0.746, 0.746, 0.752, 0.744),
    "OM-rm_xyz": (0.592, 0.586, 0.588, 0.590, 0.590, 0.587),
    "BL-LSTM": (0.629, 0.629, 0.625, 0.623, 0.631, 0.633),
    "BL-MLP": (0.267, 0.268, 0.265, 0.263, 0.267, 0.269),
}
PAPER_JNT_ACC_MEAN = {"OM": 0.747, "OM-rm_xyz": 0.589, "BL-LSTM": 0.628, "BL-MLP": 0.266}
PAPER_ERR_DIST_MEAN = {  # d / 6 per head
    "OM": (0.057, 0.059, 0.059, 0.058, 0.057, 0.058),
    "OM-rm_xyz": (0.104, 0.107, 0.107, 0.105, 0.106, 0.105),
    "BL-LSTM": (0.087, 0.088, 0.090, 0.089, 0.087, 0.087),
    "BL-MLP": (0.271, 0.273, 0.272, 0.274, 0.274, 0.273),
}
PAPER_ERR_DIST_MEAN_ALL = {"OM": 0.058, "OM-rm_xyz": 0.106, "BL-LSTM": 0.088, "BL-MLP": 0.273}
PAPER_ERR_DIST_STD = {
    "OM": (0.129, 0.131, 0.134, 0.128, 0.128, 0.129),
    "OM-rm_xyz": (0.172, 0.177, 0.177, 0.172, 0.176, 0.174),
    "BL-LSTM": (0.152, 0.154, 0.158, 0.155, 0.153, 0.153),
    "BL-MLP": (0.268, 0.268, 0.268, 0.268, 0.270, 0.269),
}
RELEASE_TOT_ACC = 0.778  # the release's best run: 7-head mean
RELEASE_EXACT_RATE = 0.234
RELEASE_LEG_ACC_UNORDERED = 0.963
