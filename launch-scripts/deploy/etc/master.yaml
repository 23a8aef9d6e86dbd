# /etc/taut/master.yaml on the master PC.
master:
  ros__parameters:
    robot: params/robots/mcdpr_4base_8cable.yaml
    rate: 100.0
    # As the bases' htlca: pretensioning ramps the tensions only.
    htlca: true
    # Hold the home pose until a /move_to goal or an /ee_target arrives.
    circle.centre: [0.0, 0.0, 0.5]
    circle.radius: 0.0
    base_timeout: 0.2
