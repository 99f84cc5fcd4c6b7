"""The camera's outputs (P3.1–3.4) as inputs of a vision controller, declared alike by all."""


def declare_camera_inputs(slave, in_view=True):
    slave.input("e_az", 0.05, "rad", "azimuth error from the camera")
    slave.input("e_el", -0.03, "rad", "elevation error from the camera")
    if in_view:
        slave.input("in_view", True, None, "target inside the field of view", type="Boolean")
