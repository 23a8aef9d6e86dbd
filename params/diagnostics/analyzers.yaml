# diagnostic_aggregator's analyzers for taut (ROS 2 parameter YAML):
#   ros2 run diagnostic_aggregator aggregator_node --ros-args --params-file params/diagnostics/analyzers.yaml
# Every taut node names its statuses taut/<node>/<component> and sends
# them once a second (and at once on an event, under taut/<node>/events):
#   taut/base_<i>/supervisor, taut/base_<i>/master,
#   taut/base_<i>/winches/cable_<c>, taut/base_<i>/events, .../transport
#   taut/master/bases, taut/master/tda, taut/master/motion, ...
#   taut/sim/physics, taut/calibration/estimate (in a namespace:
#   taut/<ns>/calibration/estimate)
# A status not heard for timeout seconds goes stale.
analyzers:
  ros__parameters:
    path: Taut
    bases:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Bases
      startswith: ['taut/base_']
      timeout: 5.0
    master:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Master
      startswith: ['taut/master']
      timeout: 5.0
    simulator:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Simulator
      startswith: ['taut/sim']
      timeout: 5.0
    calibration:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Calibration
      contains: ['/calibration/']
      timeout: 5.0
