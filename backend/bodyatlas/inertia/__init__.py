"""A body's inertial model for simulation: segments, their mass properties and the MJCF model.

    segments.py      the template cut into 14 closed segment volumes at its joints; joint centres
    inertia.py       segment densities (Dempster, the living trunk), masses, centres of mass, inertia
                     tensors; the MJCF model and the glTF extras
    joint_limits.py  the MJCF joints' hinge axes and ranges of motion
"""
