# The planar 3-DOF, 6-cable cable-driven serial manipulator of the routing
# self-calibration paper (papers/cdsm-multi-segment-self-calibration.txt,
# Sect. 4): its cable-routing configuration struct (Sect. 2.3) as a robot
# description. SI units (the paper's tables are in mm and degrees).
#
# Links 1-3: joint k turns about the y axis of link k-1's frame; link k's
# frame follows (Appendix A): R = Ry(theta_k + alpha_k1 + alpha_k2),
# t = sum of the three sub-lengths along their bent directions. Link 0 is the
# base. `nominal` is Tables 2-5's nominal column; `calibrated` holds the
# paper's calibrated values, which the simulation study takes as the truth.
#
# Table 5's digits run together in the text ("5585.260-350"); read as: link 1
# (55, 246, 55 mm, 0, 35 deg), link 2 (55, 257, 55 mm, 35, -35 deg), link 3
# (55, 85.26, 0 mm, -35, 0 deg); calibrated (54.3, 245.3, 56.4, -0.3, 34.5),
# (52.8, 258.3, 54.4, 36.4, -35.6), (55.4, 87.4, 0.6, -35.5, 0.8). With
# alpha_32 = 0, l_32 and l_33 only appear as their sum: one of the directions
# the data cannot see.
name: cdsm_3dof_6cable
# counts per metre of cable (Table 3: 22000 counts/mm = 4000 counts/mm x 22
# reduction / 4 mm lead).
transmission: 2.2e7
links:
  - id: 1
    nominal: {lengths: [0.055, 0.246, 0.055], angles: [0.0, 0.6108652382]}
    calibrated: {lengths: [0.0543, 0.2453, 0.0564], angles: [-0.0052359878, 0.6021385919]}
  - id: 2
    nominal: {lengths: [0.055, 0.257, 0.055], angles: [0.6108652382, -0.6108652382]}
    calibrated: {lengths: [0.0528, 0.2583, 0.0544], angles: [0.6352998477, -0.6213372137]}
  - id: 3
    nominal: {lengths: [0.055, 0.08526, 0.0], angles: [-0.6108652382, 0.0]}
    calibrated: {lengths: [0.0554, 0.0874, 0.0006], angles: [-0.6195918845, 0.013962634]}
# Cables: attachment points in order from the motor (the first two are
# the fixed reversing pulleys), each on a link, in that link's frame [m].
cables:
  - id: 1
    initial_length: {nominal: 0.3659, calibrated: 0.3643}
    transmission_calibrated: 22476000.0
    points:
      - {link: 0, nominal: [-0.135, 0.145, -0.17], calibrated: [-0.1347056, 0.1447175, -0.1706476]}
      - {link: 0, nominal: [-0.135, 0.0, -0.17], calibrated: [-0.1350169, -0.0008203, -0.168546]}
      - {link: 0, nominal: [-0.135, 0.0, -0.075], calibrated: [-0.1336496, -0.0004076, -0.0754996]}
      - {link: 1, nominal: [0.0894932, 0.0, -0.2926467], calibrated: [0.0903141, 0.000146, -0.2923908]}
  - id: 2
    initial_length: {nominal: 0.4102, calibrated: 0.4126}
    transmission_calibrated: 22645000.0
    points:
      - {link: 0, nominal: [0.135, 0.145, -0.17], calibrated: [0.1354817, 0.1450531, -0.169908]}
      - {link: 0, nominal: [0.135, 0.0, -0.17], calibrated: [0.1366902, -0.0014975, -0.1709204]}
      - {link: 0, nominal: [0.135, 0.0, -0.075], calibrated: [0.134512, -0.0015962, -0.0756662]}
      - {link: 1, nominal: [0.1927064, 0.0, -0.2203761], calibrated: [0.1926127, 0.0001161, -0.2203101]}
  - id: 3
    initial_length: {nominal: 0.7787000000000001, calibrated: 0.7745}
    transmission_calibrated: 21135000.0
    points:
      - {link: 0, nominal: [-0.095, 0.238, -0.17], calibrated: [-0.0940255, 0.2373885, -0.1704087]}
      - {link: 0, nominal: [-0.095, 0.0205, -0.17], calibrated: [-0.0952836, 0.0197725, -0.1695771]}
      - {link: 0, nominal: [-0.095, 0.0205, -0.075], calibrated: [-0.0947733, 0.0193083, -0.0746078]}
      - {link: 1, nominal: [0.0831839, 0.0205, -0.283636], calibrated: [0.0836958, 0.0204633, -0.2837045]}
      - {link: 1, nominal: [-0.063, 0.0205, -0.034], calibrated: [-0.0633168, 0.02044, -0.0338549]}
      - {link: 2, nominal: [-0.2104091, 0.0205, -0.2655221], calibrated: [-0.211033, 0.0218121, -0.2643562]}
  - id: 4
    initial_length: {nominal: 0.8109, calibrated: 0.8147000000000001}
    transmission_calibrated: 22286000.0
    points:
      - {link: 0, nominal: [0.095, 0.238, -0.17], calibrated: [0.0945417, 0.2373128, -0.1682358]}
      - {link: 0, nominal: [0.095, 0.0205, -0.17], calibrated: [0.0963329, 0.0219336, -0.1688182]}
      - {link: 0, nominal: [0.095, 0.0205, -0.075], calibrated: [0.0959179, 0.0215593, -0.0745564]}
      - {link: 1, nominal: [0.186397, 0.0205, -0.2113654], calibrated: [0.1853462, 0.0204809, -0.2096222]}
      - {link: 1, nominal: [0.063, 0.0205, -0.034], calibrated: [0.0625947, 0.0212907, -0.0338836]}
      - {link: 2, nominal: [-0.0844091, 0.0205, -0.2655221], calibrated: [-0.084952, 0.019312, -0.2643745]}
  - id: 5
    initial_length: {nominal: 1.1036, calibrated: 1.1062}
    transmission_calibrated: 21775000.0
    points:
      - {link: 0, nominal: [-0.055, 0.144, -0.17], calibrated: [-0.0546633, 0.1445745, -0.1706377]}
      - {link: 0, nominal: [-0.055, -0.0205, -0.17], calibrated: [-0.0537499, -0.0195351, -0.1701096]}
      - {link: 0, nominal: [-0.055, -0.0205, -0.075], calibrated: [-0.0545923, -0.0196761, -0.0736925]}
      - {link: 1, nominal: [0.0831839, -0.0205, -0.283636], calibrated: [0.0822378, -0.0198186, -0.2844778]}
      - {link: 1, nominal: [-0.063, -0.0205, -0.034], calibrated: [-0.0621101, -0.0205494, -0.0336611]}
      - {link: 2, nominal: [-0.2104091, -0.0205, -0.2545221], calibrated: [-0.2088414, -0.0204535, -0.2550402]}
      - {link: 2, nominal: [-0.063, -0.0205, -0.034], calibrated: [-0.063867, -0.0203929, -0.0347197]}
      - {link: 3, nominal: [-0.054064, -0.0205, -0.047404], calibrated: [-0.0530214, -0.0195981, -0.046134]}
  - id: 6
    initial_length: {nominal: 1.1025999999999998, calibrated: 1.0989}
    transmission_calibrated: 22636000.0
    points:
      - {link: 0, nominal: [0.055, 0.144, -0.17], calibrated: [0.0566044, 0.1442717, -0.1689483]}
      - {link: 0, nominal: [0.055, -0.0205, -0.17], calibrated: [0.0559646, -0.0201404, -0.1714271]}
      - {link: 0, nominal: [0.055, -0.0205, -0.075], calibrated: [0.0550254, -0.020433, -0.0752431]}
      - {link: 1, nominal: [0.186397, -0.0205, -0.2113654], calibrated: [0.1864638, -0.0190058, -0.2117643]}
      - {link: 1, nominal: [0.063, -0.0205, -0.034], calibrated: [0.062572, -0.0203985, -0.0342693]}
      - {link: 2, nominal: [-0.0844091, -0.0205, -0.2545221], calibrated: [-0.0840592, -0.0208294, -0.2547374]}
      - {link: 2, nominal: [0.063, -0.0205, -0.034], calibrated: [0.064547, -0.01936, -0.0342149]}
      - {link: 3, nominal: [0.054064, -0.0205, -0.123116], calibrated: [0.0549236, -0.020825, -0.1226008]}
