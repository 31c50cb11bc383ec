"""Measurement names and the ANSUR II columns they are (Gordon et al. 2014's definitions).

* `CANONICAL_MEASUREMENTS`: the design contract's ten (the API, size charts);
* `OPTIONAL_MEASUREMENTS`: limb girths and lengths and eight landmark heights (`HEIGHT_TARGETS`),
  fitted when a table has them; `MEASUREMENTS` = both, every one a synthesis target;
* `REPORTED_MEASUREMENTS`: three landmark heights and six trunk breadths and depths (`BREADTHS`), measured
  by name and compared with ANSUR II, never fitted;
* the comment below `BREADTH_MEASUREMENTS`: the ANSUR II columns the mesh does not define, and why.

How each is measured is written beside its name (definitions in `body/measurements.py`, landmark rules
in `body/landmarks.py`); `ANSUR_COLUMNS` maps every name to its column.
"""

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
) + (
    # Landmark heights fitted as targets (ANSUR II's "... height": the standing surface to the landmark,
    # vertical), measured as the landmark's height above the lowest skin vertex (the sole); landmark rules in
    # body/landmarks.py. The synthesis fits them with the length controls and its vertical re-map
    # (body/heights.py) then places each exactly at the person's height.
    "lateral_malleolus_height",  # right lateral malleolus (most lateral ankle point at the ankle joint)
    "knee_height",  # right mid-patella (ANSUR kneeheightmidpatella: most anterior knee point at the joint)
    "buttock_height",  # buttock point (greatest posterior protrusion of the buttock)
    "waist_height",  # omphalion (ANSUR waistheightomphalion: the navel, the front midline's deepest dimple)
    "chest_height",  # the bust points' mean height (ANSUR chestheight: the nipple, most anterior chest point)
    "axilla_height",  # right axilla (lowest point of the seam between the arm and the trunk)
    "suprasternale_height",  # suprasternale (jugular notch, anterior midline at the clavicles' heads)
    "cervicale_height",  # cervicale (C7, posterior midline at the neck's root joint)
)
HEIGHT_TARGETS = OPTIONAL_MEASUREMENTS[7:]
# Trunk breadths and depths, measured and compared with ANSUR II, not fitted (ANSUR II: beam caliper, standing,
# horizontal, arms at the sides): the x (breadth) or y (depth) extent of the trunk's horizontal section through
# the landmark (the arms' vertices dropped, as for the trunk girths); measurements.py says how each section is
# cut. Fitted as targets they reached ANSUR's but the ten canonical measurements fell below 95 % within tolerance
# on held-back rows (reports/synthesis.md, the third pass), so they are not targets yet.
BREADTHS = (
    "chest_breadth",  # at the bust points' height, only the chest in front of the anterior axillary folds
    "chest_depth",  # at the bust points' height, the whole section (ANSUR: nipple to the back)
    "waist_breadth",  # at the omphalion
    "waist_depth",  # at the omphalion
    "hip_breadth",  # at the trochanterion (the top of the greater trochanter, the hips' lateral protrusion)
    "buttock_depth",  # at the buttock point (the buttock's greatest posterior protrusion)
)
# Measured (by name) and compared with ANSUR II, never fitted: landmark heights whose landmark no control
# moves apart from its neighbours (reports/synthesis.md, "ANSUR II fidelity"; heights as above), and the breadths.
REPORTED_MEASUREMENTS = (
    # right acromion: the highest skin point above the shoulder joint in Anny's A-pose (arms 42 deg out), the
    # biacromial breadth's and the sleeves' end (fitted there). ANSUR takes its height standing, arms hanging at
    # the sides, so `measure` takes it on the body with the right arm lowered (`posture.arms_down`: Anny's skin
    # weights, the arm vertical, the shoulder girdle's published share); ANSUR II means put it 2-5 mm above the
    # suprasternale, Anny's A-pose 25 mm above it on the template (reports/synthesis.md, the fourth pass)
    "acromial_height",
    # right iliocristale: our rule puts it at the omphalion's height (ANSUR: 5 mm above on average); no knot
    # (too close to the omphalion's), so the person's iliocristale-omphalion offset is not followed
    "iliocristale_height",
    # right trochanterion: the most lateral hip point at the hip joint centre's height (the greater trochanter's
    # top lies level with the femoral head's centre); 10 mm above the buttock point on the template, no knot
    "trochanterion_height",
) + BREADTHS
HEIGHT_MEASUREMENTS = HEIGHT_TARGETS + REPORTED_MEASUREMENTS[:3]
BREADTH_MEASUREMENTS = BREADTHS
# ANSUR II columns a standing mesh in Anny's A-pose does not define, and why (not measured):
# bideltoidbreadth and shouldercircumference (the deltoids' breadth needs the arms hanging at the
# sides; Anny's rest pose holds them 42 deg out), bicepscircumferenceflexed (flexed muscle), every
# sitting measurement (sittingheight, kneeheightsitting, ...: another posture), span and reaches
# (arms outstretched), tenthribheight and waistbacklength/waistfrontlengthsitting (landmarks
# Anny's surface does not show: the 10th rib, the posterior waist), wristheight, tibialheight,
# lateralfemoralepicondyleheight (bony points under the skin with no surface rule here yet).
MEASUREMENTS = CANONICAL_MEASUREMENTS + OPTIONAL_MEASUREMENTS  # every one a target when a row has it
MEASURABLE = MEASUREMENTS + REPORTED_MEASUREMENTS  # what `measure` takes by name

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
    "cervicale_height": "cervicaleheight",
    "suprasternale_height": "suprasternaleheight",
    "acromial_height": "acromialheight",
    "axilla_height": "axillaheight",
    "chest_height": "chestheight",
    "waist_height": "waistheightomphalion",
    "iliocristale_height": "iliocristaleheight",
    "trochanterion_height": "trochanterionheight",
    "buttock_height": "buttockheight",
    "knee_height": "kneeheightmidpatella",
    "lateral_malleolus_height": "lateralmalleolusheight",
    "chest_breadth": "chestbreadth",
    "chest_depth": "chestdepth",
    "waist_breadth": "waistbreadth",
    "waist_depth": "waistdepth",
    "hip_breadth": "hipbreadth",
    "buttock_depth": "buttockdepth",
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
    # heights, breadths, depths: about twice ANSUR II's training-split ranges
    "cervicale_height": (1000.0, 2000.0),
    "suprasternale_height": (950.0, 1900.0),
    "acromial_height": (950.0, 1900.0),
    "axilla_height": (850.0, 1750.0),
    "chest_height": (800.0, 1700.0),
    "waist_height": (650.0, 1450.0),
    "iliocristale_height": (650.0, 1450.0),
    "trochanterion_height": (550.0, 1250.0),
    "buttock_height": (550.0, 1250.0),
    "knee_height": (300.0, 700.0),
    "lateral_malleolus_height": (30.0, 130.0),
    "chest_breadth": (180.0, 450.0),
    "chest_depth": (150.0, 450.0),
    "waist_breadth": (180.0, 550.0),
    "waist_depth": (120.0, 500.0),
    "hip_breadth": (230.0, 550.0),
    "buttock_depth": (150.0, 450.0),
}
