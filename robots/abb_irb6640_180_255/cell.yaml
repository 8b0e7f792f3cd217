# Robot cell: ABB IRB 6640-180/2.55 carrying a Micro-Epsilon scanCONTROL 2600-100 line scanner.
# The seed article's robot, its links as boxes and cylinders (the default cell is the IRB 6640-185/2.80
# with the real link shapes, ../abb_irb6640_185_280). Every key is described in docs/cell.md.
#
# Units: every length in millimetres, every angle in degrees.
# A pose is {x, y, z, rx, ry, rz}: translation in mm, then fixed-axis rotations about x, y, z in
# degrees, applied in that order (R = Rz(rz) @ Ry(ry) @ Rx(rx)), the same convention as
# workbench.frames.pose_from_xyz_rpy_deg. A pose named T_a_b gives frame b seen from frame a
# (p_a = T_a_b @ p_b). Omitted pose keys default to 0.
# Read by workbench.robot.cell.load_cell.

robot:
  name: "ABB IRB 6640-180/2.55"
  urdf: irb6640_180_255.urdf      # path relative to this file (the URDF itself is in metres)
  tool_frame: tool0               # the controller's tool0 / flange frame, +Z out of the flange
  # No link pairs are exempt from the checks (allowed_collisions, docs/cell.md): only the pairs joined
  # by one joint go unchecked. The lower arm (link_2), forearm (link_4) and flange (link_6) are
  # several boxes and cylinders each (make_shapes.py, from slabs of the 2.80 cell's hulls), so the
  # forearm clears the lower arm and the flange clears the wrist fork at rest and over the range
  # the planner uses (joint 3 within -80 .. +50 deg, |joint 5| <= 100 deg keep the 10 mm clearance;
  # tests/robot/test_robot_collision.py checks home and sampled poses).
  # Home (joint_1 .. joint_6, deg): lower arm 20 deg back, forearm level, flange pointing down.
  home: [0.0, -20.0, 20.0, 0.0, 90.0, 0.0]
  # Cable-wrap limits (deg) of the scanner cable, inside the URDF limits.
  cable_wrap:
    joint_4: [-180.0, 180.0]
    joint_6: [-200.0, 200.0]
  # Closed-form (OPW) kinematic parameters of the same arm (robot-facts.md; opw_kinematics naming),
  # lengths in mm, offsets in deg; the OPW tool frame equals tool0. Optional: without them the
  # numerical IK works alone (no closed-form seeds of the arm configurations).
  opw:
    a1: 320.0
    a2: -200.0
    b: 0.0
    c1: 780.0
    c2: 1075.0
    c3: 1142.0
    c4: 200.0
    offsets: [0.0, 0.0, -90.0, 0.0, 0.0, 0.0]
    signs: [1, 1, 1, 1, 1, 1]

collision:
  clearance_mm: 10.0   # every checked pair must stay this far apart

scanner:
  name: "Micro-Epsilon scanCONTROL 2600-100"
  # Hand-eye: the scanner frame seen from tool0. No calibrated value exists for our cell; this is
  # the plausible default mounting: scanner origin (laser exit) 150 mm out along tool0 +Z and
  # 60 mm off-axis along tool0 +X; identity rotation, so the laser (+Z of the scanner frame) points
  # along tool0 +Z. Replace with the calibrated value when there is one: either its pose here, or
  # `T_flange_scanner_file: RESULT.json` (the output of `workbench calibrate`, path relative to this
  # file) instead of this entry.
  T_flange_scanner: {x: 60.0, y: 0.0, z: 150.0, rx: 0.0, ry: 0.0, rz: 0.0}
  # Housing (33 x 85 x 96 mm box), described in the scanner frame:
  #   size x = 85 mm along the laser line (scanner +X),
  #        y = 33 mm along the motion (scanner +Y),
  #        z = 96 mm along the laser (scanner +Z).
  # The housing sits behind the laser origin: it spans z = -96 .. 0 in the scanner frame, so its
  # centre is at z = -48 mm.
  housing:
    size: [85.0, 33.0, 96.0]
    T_scanner_housing: {x: 0.0, y: 0.0, z: -48.0, rx: 0.0, ry: 0.0, rz: 0.0}   # box centre

  # What else rides on the flange, as collision shapes in the tool0 frame (T_flange_shape = shape
  # centre; a cylinder's axis is its +Z). Envelopes, not drawings:
  # - bracket: the adapter plate and arm between the flange (z = 0) and the housing's back
  #   (z = 54): x -27.5 .. 102.5, y -30 .. 30, z 0 .. 54 mm.
  # - cable: the scanner cable leaving the housing's side connector and running back to the flange,
  #   radius 10 mm, z 0 .. 120 mm at x = 115 mm (beyond the housing's +X side at 102.5 mm).
  tool_shapes:
    - name: bracket
      box: [130.0, 60.0, 54.0]
      T_flange_shape: {x: 37.5, y: 0.0, z: 27.0}
    - name: cable
      cylinder: {radius: 10.0, length: 120.0}
      T_flange_shape: {x: 115.0, y: 0.0, z: 60.0}

part:
  # Default placement of the part frame in the robot base frame. Parts are surface patches (up to
  # about 1000 x 500 mm, normals up, +Z of the part frame) scanned from about 240 mm above; at
  # x = 1600 mm the scanner's wrist stays well inside the 2.55 m reach for the whole patch and for
  # tilted views.
  T_base_part: {x: 1600.0, y: 0.0, z: 600.0, rx: 0.0, ry: 0.0, rz: 0.0}

table:
  # The table is a box standing on the floor (robot base plane z = 0) in front of the robot. Its top
  # surface is at z = 590 mm, 10 mm below the part origin, so a part whose surface sits at part z = 0
  # does not touch it. Centre and size in the robot base frame; the box is axis-aligned unless
  # rz (deg, about base +Z) is given.
  size: [1200.0, 800.0, 590.0]
  centre: [1600.0, 0.0, 295.0]
  rz: 0.0

# Risers (fixture blocks) the part can stand on: the automatic placement chooses one per set-up
# when the table would block the arm or the scanner (lines over low walls and edges near the
# table top need the scanner beside or below the part's bottom). A riser is a block under the
# part's footprint (its xy bounding box grown by margin_mm) from the table top to the part's
# lowest point; the part is lifted by its height. 0 is the part on the table top. On the 300 mm
# riser a point 200 mm above the part's bottom seen from 240 mm above at the table's far corner
# (x 2200, y 400 mm) is 2.0 m from joint 2, inside the 2.23 m wrist-centre reach of the 2.55 (a2, c2, c3 of
# the opw entry); three heights keep the search within its 30 s budget.
risers:
  heights_mm: [0.0, 150.0, 300.0]
  margin_mm: 0.0
