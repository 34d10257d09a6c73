# The single description of the robot. Validated at load (hardware/config.py); errors name file and key.
# Units SI. Frames: base_link on the floor (x forward, z up); torso_lift_link moves up with the torso.
# Camera extrinsics give the camera *body* frame (x forward, y left, z up) in its parent frame;
# the OpenCV optical frame (x right, y down, z forward) is derived from it.
robot:
  name: fetch-legs

cameras:
  - name: front                # RealSense D455-like head camera
    role: tracking             # tracking: drives visual odometry; mapping: feeds the splat only
    model: realsense_d455
    resolution: [848, 480]     # width, height (native)
    intrinsics: {fx: 446.9, fy: 446.9, cx: 424.0, cy: 240.0}   # ~87 deg HFOV
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]                      # k1 k2 p1 p2 k3 (plumb bob)
    depth: {min_m: 0.4, max_m: 6.0}
    parent: torso_lift_link
    extrinsic: {xyz: [0.20, 0.0, 0.72], rpy: [0.0, 0.30, 0.0]}  # ~1.10 m up at torso 0, pitched down
  - name: left                 # ZED 2-like, facing the robot's left
    role: mapping
    model: zed2
    resolution: [1280, 720]
    intrinsics: {fx: 448.1, fy: 448.1, cx: 640.0, cy: 360.0}   # ~110 deg HFOV
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
    depth: {min_m: 0.3, max_m: 10.0}
    parent: torso_lift_link
    extrinsic: {xyz: [0.0, 0.17, 0.42], rpy: [0.0, 0.25, 1.5708]}
  - name: right                # ZED 2-like, facing the robot's right
    role: mapping
    model: zed2
    resolution: [1280, 720]
    intrinsics: {fx: 448.1, fy: 448.1, cx: 640.0, cy: 360.0}
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
    depth: {min_m: 0.3, max_m: 10.0}
    parent: torso_lift_link
    extrinsic: {xyz: [0.0, -0.17, 0.42], rpy: [0.0, 0.25, -1.5708]}

base:                          # differential drive (Fetch values)
  wheel_radius_m: 0.0605
  track_width_m: 0.37476
  footprint_radius_m: 0.30
  max_linear_velocity: 1.0     # m/s
  max_angular_velocity: 4.5    # rad/s
  max_linear_acceleration: 0.75   # m/s^2
  max_angular_acceleration: 3.0   # rad/s^2
  command_timeout_s: 0.25      # watchdog: no command for this long -> stop

torso:                         # prismatic lift
  min_height_m: 0.0
  max_height_m: 0.386
  max_velocity: 0.1            # m/s
  max_acceleration: 0.5        # m/s^2
  origin_xyz: [-0.086, 0.0, 0.377]   # torso_lift_link in base_link at height 0

hardware:
  base:
    driver: canopen            # CiA 402 wheel drives, profile velocity mode
    can_interface: virtual     # python-can interface: socketcan on the robot, virtual in simulation
    can_channel: legs0
    bitrate: 500000
    left_node_id: 1
    right_node_id: 2
    encoder_counts_per_rev: 16384   # at the wheel (after the gearbox)
    heartbeat_period_ms: 100
    heartbeat_timeout_ms: 300
    left_polarity: 1           # drive counts sign for robot-forward motion; the motors are mirrored,
    right_polarity: -1         # so the right drive counts down when its wheel rolls forward
  torso:
    driver: serial
    port: /dev/ttyUSB0         # in simulation the emulator's pseudo-terminal replaces it
    baudrate: 115200
    timeout_s: 0.1             # per attempt: request sent -> valid reply
    retries: 3                 # extra attempts after a timeout (same sequence number)
    poll_period_s: 0.05        # the driver's status poll; also feeds the controller's 1 s host watchdog
    stall_timeout_s: 0.5       # motion commanded but < stall_min_progress_m over this long -> TorsoFault
    stall_min_progress_m: 0.002

mapping:
  tracking_camera: front
  image_downscale: 4           # training images: native / 4 (848x480 -> 212x120), as public LEGS
  keyframe:
    min_translation_m: 0.10
    min_rotation_deg: 10.0
    max_overlap: 0.85
  ba_every_n_keyframes: 150
  seeds_per_keyframe: 500
  max_gaussians: 300000

language:
  encoder: compact             # compact: bundled sim-trained CNN + MiniLM (CPU); clip: OpenCLIP ViT-B/16 (GPU)
  clip_model: laion/CLIP-ViT-B-16-laion2B-s34B-b88K   # Hugging Face id (transformers format), from the local cache
  clip_path: null              # or a local folder with the CLIP weights; wins over clip_model
  compact_weights: null        # null: the weights bundled with the project
  crop_pyramid: {n_scales: 7, min_scale: 0.10, max_scale: 0.45}   # fractions of the image height (LEGS)
  pyramid_keyframe:            # training views that also embed a crop pyramid (~0.3 s of CPU per view and
    min_translation_m: 0.30    # camera): moved or turned this much from the last that did, or overlapping
    min_rotation_deg: 10.0     # it this little; a GPU can afford mapping.keyframe's policy here. Turns
    max_overlap: 0.60          # keep mapping.keyframe's 10 deg: a scan in place sees far objects once
  negatives: [object, things, stuff, texture]                       # LERF canonical negatives
  query_scales: 30             # scale search: linspace(0, max_query_scale, query_scales)
  max_query_scale: 1.5
  pixel_fraction: 0.25         # share of pixels whose field output is supervised per step (LEGS)
  found_threshold: 0.55        # relevancy under this is NOT_FOUND

navigation:
  grid_resolution_m: 0.05
  obstacle_band_m: [0.10, 1.80]
  standoff_m: [0.60, 0.70]
  standoff_extra_m: 0.60       # no free pose in standoff_m (object deep on a wide surface, a toy on a sofa
                               # behind a coffee table): try the nearest ring up to this much farther
  standoff_clearance_m: 0.10   # prefer standoffs this far inside the free space: one at the inflation edge
                               # turned occupied on a replan as mapping thickened a desk's edge
  min_opacity: 0.5             # Gaussians below this opacity (floaters) leave the grid alone
  extent_sigma: 2.0            # a Gaussian spans mean +- this many std-devs (vertically and in its xy footprint)
  floor_max_z_m: 0.05          # a Gaussian centred below this is floor, however round (fresh depth seeds)
  obstacle_splat_radius_m: 0.05  # cap on an obstacle Gaussian's xy footprint (round seeds reach ~0.15 m;
                               # the footprint inflation closes the gaps between sparse seeds)
  min_obstacle_gaussians: 2    # obstacle Gaussians a cell needs within obstacle_cluster_m (one covering it)
                               # to be occupied: a lone floater's 0.3 m inflation cut a grocery aisle off
  obstacle_cluster_m: 0.20     # ... so a line of sparse seeds on a thin shelf board's edge counts (its cells
                               # had read free: floor footprints reach under it), a lone floater does not
  floor_splat_radius_m: 0.30   # cap on a floor Gaussian's footprint (free evidence; obstacles win over it)
  trail_free_radius_m: 0.25    # disc around each past robot position marked free (< footprint: pose error)
  path_clearance_m: 0.10       # plans keep this much beyond the footprint from mapped obstacles where the room
                               # allows (a path at exactly the footprint radius scraped a dining chair, which
                               # turned the base 15 deg unseen by the wheels); tighter gaps: the footprint alone
  path_centring_m: 0.35        # then the path is pushed this far inside the inflated free space where the room
                               # allows (a grocery aisle's middle): RRTConnect's paths hug the inflation edge,
                               # and on six grocery maps the base would have passed a median 0.15 m from the
                               # shelves beyond its footprint (0.30 m centred; docs/navigation.md)
  footprint_padding_m: 0.05    # obstacles are inflated by the footprint plus this: mapped furniture edges lie
                               # a few cm inside the real ones (edge seeds, 5 cm cells), and a standoff at the
                               # bare footprint's edge left the base touching a dining table for 69 s
  blind_radius_m: 1.2          # floor this near the robot is below every camera's view: plans may cross it
  frontier_min_cells: 15       # frontier clusters smaller than this (0.75 m at 5 cm) are not worth a stop
  follower:                    # regulated pure pursuit; the base driver enforces base.* limits below it
    rate_hz: 20.0
    cruise_speed: 0.4          # m/s (<= base.max_linear_velocity): slow enough for online mapping
    max_angular_speed: 1.2     # rad/s (<= base.max_angular_velocity)
    lookahead_m: 0.5
    turn_in_place_deg: 30.0    # heading error above this: rotate on the spot first (keeps close to the path)
    regulate_radius_m: 0.9     # slow down on curves tighter than this radius
    goal_tolerance_m: 0.10
    yaw_tolerance_deg: 5.0
    blocked_check_period_s: 0.5   # how often the caller's is_blocked(path_remaining) runs

ros2:                          # hardware/ros2_robot.py and skills/ros2 (docs/ros2.md)
  domain_id: 42                # explicit ROS_DOMAIN_ID (legs ros2 ... --domain-id overrides)
  discovery_range: LOCALHOST   # ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST keeps the nodes on this machine;
                               # SUBNET for a robot + GPU desktop pair
  camera_rate_hz: 5.0          # rig captures published per second (every camera, RGB + depth + info)
  odom_rate_hz: 50.0           # /odom (a read of the driver's state)
  status_rate_hz: 10.0         # /joint_states and /base/status, /torso/status (each a torso serial round trip)
  map_publish_period_s: 2.0    # Gaussians cloud, occupancy grid, markers
  frame_timeout_s: 2.0         # the mapper side reports a hardware fault when no capture arrives this long
  max_query_length: 200        # FindObject goals with longer queries are rejected
