"""Accuracy: error-source analysis and kinematic calibration (thesis §2.3, §6.6; docs/calibration.md).

Public API::

    from tiarapost.calibration import params, sensitivity, identify, plan, measure, io
    cal = identify.identify(nominal, io.read_measurements("meas.csv"))   # -> Calibration
    io.write_machine_file("cal.toml", io.machine_source_path(None), cal.machine)
    G, n, slides = plan.plan(nominal, 50, rng, dofs=5)
    meas = measure.simulate(nominal, truth, G, n, noise_mm, rng, slides=slides)
    rows = sensitivity.table61(nominal, *sensitivity.rectangle_path())
    J = params.pose_jacobian(m, G, n, dofs=5)               # (N, 5, 54) linearised error map
"""
