# /etc/taut/base_N.yaml on mobile base N's computer (install copies this
# template; base_id comes from the unit's instance name).
/**:
  ros__parameters:
    robot: params/robots/mcdpr_4base_8cable.yaml
    rate: 500.0
    # The EE pose at power-on, where the winch lengths are known.
    home_pose: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
    # Axial stiffness EA of the cables [N] (stretch compensation, HTLCA gains):
    # measure yours; 1000 N is the simulated prototype's (params/scenarios).
    cable_ea: 1000.0
    # The winches' position servo lag [s], which the set-points lead by: the
    # time constant of one winch's response to a small step (63 %). Measure
    # yours; 10 ms is the simulated prototype's (0 = no lead).
    winch_lag: 0.01
    htlca: true
    load_cell_range: 49.0
    command_timeout: 0.25
