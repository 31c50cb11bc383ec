"""Canonical measurement names (the design notes' contract), optional ones, and the ANSUR II columns they map to."""

CANONICAL_MEASUREMENTS = (
    "stature",
    "chest_girth",
    "waist_girth",
    "hip_girth",
    "neck_girth",
    "neck_base_girth",
    "sleeve_length",  # centre back neck over shoulder and elbow to wrist
    "sleeve_outseam",  # shoulder (acromion) to wrist
    "inseam",
    "shoulder_breadth",
)

# Optional measurements: read from a table, fitted by the synthesis and measured by `measure` when a
# table has them (ANSUR II does); never required, and not part of the ten-name contract above.
OPTIONAL_MEASUREMENTS = (
    "thigh_girth",  # right thigh, horizontal, at the gluteal furrow (just below the buttock)
    "calf_girth",  # right calf, largest horizontal girth
    "lower_thigh_girth",  # right thigh, horizontal, just above the knee (suprapatella)
    "wrist_girth",  # right wrist, perpendicular to the forearm, at the stylion
    "forearm_girth",  # right forearm, largest girth perpendicular to it
    "foot_length",  # right foot, heel to the tip of the longest toe
    "hand_length",  # right hand, stylion to the tip of the middle finger
)
MEASUREMENTS = CANONICAL_MEASUREMENTS + OPTIONAL_MEASUREMENTS

ANSUR_COLUMNS = {
    "stature": "stature",
    "chest_girth": "chestcircumference",
    "waist_girth": "waistcircumference",
    "hip_girth": "buttockcircumference",
    "neck_girth": "neckcircumference",
    "neck_base_girth": "neckcircumferencebase",
    "sleeve_length": "sleevelengthspinewrist",
    "sleeve_outseam": "sleeveoutseam",
    "inseam": "crotchheight",
    "shoulder_breadth": "biacromialbreadth",
    "thigh_girth": "thighcircumference",
    "calf_girth": "calfcircumference",
    "lower_thigh_girth": "lowerthighcircumference",
    "wrist_girth": "wristcircumference",
    "forearm_girth": "forearmcircumferenceflexed",  # fist clenched; ours is relaxed (reports/inertia.md)
    "foot_length": "footlength",
    "hand_length": "handlength",
}

# Plausible adult ranges in mm, used to reject rows such as "a chest of 5 mm" or "a stature of 4 m".
# Wide on purpose: ANSUR II's own extremes sit well inside them.
PLAUSIBLE_RANGE_MM = {
    "stature": (1200.0, 2300.0),
    "chest_girth": (600.0, 1700.0),
    "waist_girth": (500.0, 1800.0),
    "hip_girth": (650.0, 1800.0),
    "neck_girth": (250.0, 600.0),
    "neck_base_girth": (300.0, 700.0),
    "sleeve_length": (600.0, 1100.0),
    "sleeve_outseam": (400.0, 800.0),
    "inseam": (550.0, 1100.0),
    "shoulder_breadth": (280.0, 550.0),
    "thigh_girth": (300.0, 1100.0),  # ANSUR II: 412-868 mm
    "calf_girth": (200.0, 700.0),  # ANSUR II: 266-523 mm
    "lower_thigh_girth": (200.0, 850.0),  # ANSUR II: 290-600 mm
    "wrist_girth": (100.0, 300.0),  # ANSUR II training split: 134-216 mm
    "forearm_girth": (150.0, 500.0),  # ANSUR II training split: 217-402 mm
    "foot_length": (150.0, 400.0),  # ANSUR II training split: 198-316 mm
    "hand_length": (120.0, 300.0),  # ANSUR II training split: 145-235 mm
}
