# Settings of every stage, grouped by stage. A stage depends only on the keys it reads.

parallel:
  # How the per-sequence stages (raw_mocap, static_grasps, obman_seqs, frames, cube, sphere,
  # fit_mano, evaluate) fan out: process (each stage's `workers` processes on this machine) |
  # ray (a Ray task per job over a Ray cluster's CPUs; pip install 'gears[ray]'; the data folder
  # must be shared by the nodes). The outputs are the same bytes either way.
  backend: process
  ray_address: null       # ray: null = start a local Ray instance per stage | auto = this machine's cluster | ray://host:10001

hand:
  # The MANO-format right-hand model every stage loads. Default: the open hand built by
  # the hand_model stage. To use the real MANO: point this at your MANO_RIGHT.pkl.
  model_path: data/hand/open_hand_right.pkl

hand_model:
  pitch: 0.005            # marching-cubes grid (m); sets the vertex count (~2300 at 5 mm)
  relax_iterations: 20    # mesh evening passes (vertices re-projected onto the surface)
  skin_iterations: 4      # skinning-weight diffusion passes (blend about +-8 mm at joints)
  regressor_band: 0.004   # half-width (m) of the vertex ring regressed into each joint
  pose_samples: 4000      # grasp poses behind hands_components / hands_mean
  seed: 0

data:
  # where the MoCap comes from: synthetic (generated, the default) | grab (your GRAB copy) |
  # intercap (your InterCap copy; needs smplx_model_dir)
  source: synthetic
  root: data/raw_mocap    # grab: the GRAB root (holding grab/, tools/); intercap: the root holding Res/, objs/
  skip_bad: false         # true: report a bad file and go on with the rest
  smplx_model_dir: null   # source intercap: the folder of SMPLX_{MALE,FEMALE,NEUTRAL}.npz (licensed)

objects:
  source: grab            # grab (from myosuite; primitives if absent) | primitives | folder
  folder: null            # a folder of ply/obj/stl meshes (metres) when source is folder
  sample_points: 8192     # dense surface sample per object, for the sensors
  seed: 0

object_variants:
  # More training objects: seeded copies of every training object, each stretched by its own
  # factor along each axis (new curvatures and proportions; held-out objects are never copied).
  per_train_object: 0     # copies per training object (0: none)
  scale: [0.75, 1.3]      # range of each axis's factor
  seed: 0

raw_mocap:
  seed: 0
  sequences_per_train_object: 8
  sequences_per_heldout_object: 8
  subjects: 10
  left_fraction: 0.33
  release_fraction: 0.5
  workers: 2
  objects: null           # null: every library object; or a list of names
  grid_pitch: 0.003       # signed-distance grid (m) used while synthesizing
  retries: 2              # a sequence whose grasp search failed tries again with this many other seeds
  grasp_type_weights: [1.0, 1.0, 1.0, 1.0]  # odds of the grasp types power, precision, tripod, lateral
  pinch_free_curl: null    # [lo, hi]: in tip pinches ring and pinky close to this share of their limits (null: fully)

static_grasps:
  seed: 0
  grasps_per_object: 6
  splits: [train]         # held-out objects stay unseen
  subjects: 10
  left_fraction: 0.33
  workers: 2
  grid_pitch: 0.003

frames:
  fps: 30                  # resampled frame rate (GRAB's 120 -> every 4th frame)
  max_wrist_distance: 0.5  # m: frames whose wrist is farther from the object are dropped
  min_frames: 30           # shortest interaction segment kept
  require_contact: true    # a segment must contain a frame where this hand touches the object
  sides: [right, left]     # hands read from each file (left hands are mirrored to right)
  workers: 2
  obman_roots: [data/obman_seqs]  # GRAB-layout roots of sequences synthesized from static grasps
  real_roots: [data/real_mocap]  # GRAB-layout roots of real captures ([data/real_mocap]: the real_mocap stage's takes);
                           # only their train-object segments join (the train split, origin real)

sensor:
  cube:
    side: 0.18             # m (the paper); the published code: 0.24 with center [-0.12, -0.12, 0]
    center: null           # m, wrist frame; null: the centre of the rest-pose hand's bounding box
    n_points: 2000         # object surface samples per frame inside the cube
    max_wrist_distance: 0.2  # m: a wrist farther from the object gives an empty (masked) crop
    sample_points: 8192    # dense surface sample per object the sensors index (KD-tree)
    seed: 0
    workers: 2
  sphere:                  # the sphere sensor at the initialized joints (stage `sphere`)
    radius: 0.025          # m (the paper); 0 disables the joint-local features (Table 3: r = 0)
    k: 64                  # points kept per joint (a random subset of those within the radius); paper: 300
    seed: 0
    workers: 2

obman_seqs:
  seed: 0
  frames: 60                # sequence length at 30 fps
  pose_noise: 0.1           # rad: std of the noise on hands_mean for the source pose
  rotation_noise_deg: 15.0  # deg: std of each axis-angle component perturbing the target rotation
  iv_threshold_cm3: 2.0     # a sequence whose largest per-frame IV exceeds this is dropped
  iv_pitch: 0.005           # IV voxel pitch (m)
  workers: 2
  source: synthetic         # synthetic (data/static_grasps) | obman (a real ObMan root)
  root: data/static_grasps  # the ObMan-layout root
  shapenet_root: null       # real ObMan: the ShapeNetCore.v2 folder
  split: train

# Training. The defaults are a CPU profile: the three training stages below take about 15 min on this
# 2-core machine. Paper scale (a GPU; the published code): profile: paper, epochs: 500,
# batch_size: 16, lr: 5e-4, t0: 50, eta_min: 5e-5, cube_points: 2000, sensor.sphere.k: 300,
# train_init.stride: 15, threads: 0 (torch's default).
train_init:
  profile: default         # network sizes (model/profiles.py): default (CPU) | paper
  epochs: 10
  batch_size: 32           # windows per step
  lr: 0.002
  t0: 10                   # cosine warm-restart period (epochs)
  eta_min: 0.00005
  seed: 0
  cube_points: 128         # of the 2000 cached cube samples per frame (paper: 2000)
  use_synthetic: true      # false: leave out the synthesized ObMan sequences (Table 3)
  window: 10               # the initializer is per frame: short windows = more varied batches (paper: 30)
  stride: 10               # non-overlapping: each frame once an epoch (paper: 15)
  threads: 1               # torch threads: one, as every training: `make repro` runs GEARS's trainings beside the
                           # baselines' (gears/repro.py), two 1-thread trainings at once do 1.35-1.54x the work of
                           # one on 2 threads (docs/experiments.md, 12-21); alone, 2 threads are 1.3x faster than 1
  workers: 0               # DataLoader processes
  cache_segments: 1024     # segments kept in memory, their cube points built (~0.4 MB each here; all of
                           # the default data's 556: reading them again each epoch took 13 of 33 s)
  device: auto             # auto (cuda when torch sees a GPU, else cpu) | cpu | cuda
  shape_input: true        # the network reads each sequence's subject shape (MANO beta; zeros when unknown)
  shape_dropout: 0.5       # shape_input: share of training sequences fed zeros instead, to learn the unknown shape
  real_repeat: 1           # each training window of a real capture (frames.real_roots) drawn this many times an epoch

init_joints:
  train_mode: kfold        # none | noise | kfold: how the train split's joints are made test-like (chosen on val; docs/design.md)
  folds: 2                 # kfold: models trained on the other folds' objects predict each fold
  seed: 0
  chunk_frames: 512
  threads: 1               # as train_init.threads
  device: auto             # the initializer's passes (and the kfold trainings: train_init.device)
  error_scale: 1.0         # diagnosis only (issue 16's ceiling): store truth + this fraction of each error; 1 = as is

train_disp:
  enabled: true            # false: no displacement network (Table 3: w/o displacement)
  profile: default         # default (CPU: d=64, 1 block) | paper (d=256, 4 heads, 2 blocks)
  use_attention: true      # false: per-token MLP layers instead of attention (Table 3)
  loss: distance           # distance: mean joint distance (m, the MPJPE) | mse: the paper's squared error (chosen on val; docs/design.md)
  surface_weight: 0.3      # + this times the error of the joints' distance to the sensed surface (0: none; chosen on val, docs/experiments.md)
  select_best: true        # keep the weights with the lowest val loss, the untrained start (zero
                           # displacement) included: the network must beat the initializer on unseen objects
  epochs: 8
  batch_size: 16
  lr: 0.001
  t0: 8
  eta_min: 0.00005
  seed: 0
  use_synthetic: true
  window: 30
  stride: 15
  threads: 1               # as train_init.threads
  workers: 0
  cache_segments: 1024     # segments kept in memory, their sphere points built (~3.3 MB each at k = 64:
                           # 1.8 GB for all 556; fewer than the segments builds each one again per window)
  device: auto             # auto (cuda when torch sees a GPU, else cpu) | cpu | cuda
  real_repeat: 1           # as train_init.real_repeat

# Inference on the held-out splits (stages predict -> fit_mano -> evaluate; also `gears predict`).
# The frame rate and sensor settings come from the model files (models/*.pt record what they were
# trained on); a frames.fps, sensor.cube / sensor.sphere or train_init.cube_points here that
# disagrees with them is refused.
predict:
  splits: [test, val]
  window: 30                # displacement-network window (frames) and stride; overlaps are averaged
  stride: 15
  refine_iterations: 0      # >0: re-sense at the refined joints and run the displacement net again
  seed: 0                   # sphere-sensor sampling
  chunk_frames: 512
  threads: 1                # torch threads (1 is fastest on this loaded 2-core machine)
  device: auto              # the networks' passes: auto (cuda when torch sees a GPU, else cpu) | cpu | cuda

fit_mano:
  iterations: 5             # L-BFGS outer steps (each up to 10 inner iterations)
  betas: 1000.0             # regularizer weights (energy in mm^2 summed over frames and joints; see model/fit_mano.py)
  pose: 0.01
  smooth: 0.1
  accel: 0.01
  penetration: 3.0          # weight of the hand's depth inside the object (mm^2 per vertex and frame; 0: the
                            # paper's joints-only fit; chosen on val, docs/design.md "MANO fitting")
  penetration_steps: 2      # L-BFGS outer steps with the penetration term, after the joint fit
  threads: 1
  workers: 2                # processes (one object's segments each)
  device: cpu               # the L-BFGS fits: cpu | cuda | auto (small per-segment problems: the CPU's processes)

evaluate:
  splits: [val, test]       # held-out objects: val for every choice, test for the final results only
  iv_pitch: 0.005           # m
  methods: [toch, manipnet, grip]  # the Table 1 baselines scored beside GEARS (data/baseline_fits/<method>)
  workers: 2                # processes (one object's segments each)
  threads: 1
  given_shape: true         # every method given each segment's true shape, as GRAB gives each subject's: GEARS's
                            # initializer reads it, every MANO fit holds it, the mean pose is built with it
                            # (read by predict, fit_mano and fit_baseline too)

render:
  # pictures of the fitted hands (plots/predict/{split}/); nothing in them is scored
  splits: [val, test]       # each needs data/fits/{split}.parquet (predict.splits)
  sequences: 3              # segments (distinct objects) of each split drawn
  frames: 2                 # PNG stills per drawn segment (ground truth beside every fitted variant)
  video_splits: [test]      # splits whose drawn segments also get an MP4 (ground truth | full | init_only)
  workers: 2                # processes, one drawn segment each
  threads: 1

# The paper's Table 1 baselines (model/baselines/; facts: ../shared/BASELINES.md), CPU-sized,
# trained on the same data and splits, fitted and scored by the same fit_mano and evaluate code.
# Each method's settings are split: baseline_features.<method> (what its cached features depend
# on: stage baseline_features) and baselines.<method> (network, training, inference).
baseline_features:
  workers: 2               # processes of the extraction (one object's segments each)
  toch:
    n_points: 256          # object points per segment (farthest point sample of the object sample)
    max_dist: 0.1          # m: longest valid ray
    ray_faces: 1000        # triangles of the decimated hand the rays are cast on (0: all)
    target_shape: subject  # target field's hand: "subject" template or "zero" shape
  manipnet:
    fps: 30.0                 # the frames cache's rate
    traj_samples: 21          # trajectory samples over t-traj_span .. t+traj_span
    traj_span: 0.5            # s
    grid_cells: 10            # ambient grid: cells per side
    grid_side: 0.18           # ambient grid: cube side (m)
    grid_palm_offset: 0.04    # grid centre: rest middle knuckle + this toward the palm (m)
    grid_finger_offset: 0.02  # ... + this along the fingers (m)
    ray_vertices: 100         # palm-side vertices of the ray sensor
    sensor_times: 6           # ray/distance sensors at this many times over t .. t+sensor_span
    sensor_span: 0.5          # s
    ray_far: 0.1              # ray sensor clamp outside (m)
    ray_inside: 0.02          # ray sensor clamp inside (as -ray_inside, m)
    dist_far: 0.1             # joint distance clamp (m)
  grip:
    bps_points: 256          # BPS basis points, uniform in the palm-side half ball
    bps_radius: 0.2          # m, radius of that half ball (centred at the mean hand's middle knuckle)
    bps_seed: 0              # seed of the basis
    object_points: 2048      # first points of the object sample every distance is measured to (GRIP: 2048)
    n_field: 99              # farthest-point hand vertices: features exp(-50 d) and the interaction field
    horizon: 10              # frames t..t+9 of the mean vertex distance and its velocity

baselines:
  toch:
    window: 30             # frames per network window
    train_stride: 30       # frames between training windows
    predict_stride: 15     # frames between inference windows (overlaps averaged)
    enc_widths: [16, 32]   # encoder point blocks (after the 11 or 17 inputs)
    gru_hidden: 64         # encoder bidirectional GRU
    latent: 32             # latent per frame
    dec_hidden: 32         # decoder bidirectional GRU
    dec_widths: [32]       # decoder point blocks (before the 5 outputs)
    input_skip: true       # the decoder also sees each point's input field (ours)
    wrist_input: true      # the network also sees each point in the wrist's frame (ours)
    residual: true         # corr / dist heads: offsets from the input's where it has a hit (ours)
    pos_weight: 6.0        # BCE positive weight of the mask
    w_corr: 20.0           # weight of the corr loss
    w_dist: 5.0            # weight of the contact-weighted dist loss
    time_reverse: 0.5      # probability of a time-reversed training window
    epochs: 6
    batch_size: 16
    lr: 0.0008
    t0: 6                  # cosine period (epochs): one decay over the run
    eta_min: 0.0001
    seed: 0
    threads: 1             # as train_init.threads
    mask_threshold: 0.9    # predicted mask probability (pos_weight 6 inflates it); chosen on val
    fit_steps: 40          # Adam steps of the hand fit to the corrected field (wrist kept at the trajectory)
    fit_lr: 0.1
    fit_w_smooth: 0.1      # pose smoothness weight
    fit_w_prior: 1.0e-05   # pull toward the train mean pose
    fit_max_dist: 0.01     # m: only points of |predicted dist| <= this are fitted
    fit_pca: 0             # 0: fit the 45-D axis-angle pose; n: n PCA coefficients
    fit_betas: false       # fit one shape per segment (start and prior: the train mean)
    fit_w_betas: 0.001
  manipnet:
    contact_far: 0.03         # output contact value: clamp(d, 0, contact_far) / contact_far
    encoder: 256              # each encoder's width (concatenated: 3x = 768)
    layers: 3                 # dense-residual layers
    dropout: 0.1              # on the hidden layers
    pose_noise: 2.0           # training noise on the current pose, in its standard deviations (chosen on val)
    epochs: 6
    batch_size: 256
    lr: 0.001
    eta_min: 1.0e-05          # cosine annealing floor (t0 = epochs)
    seed: 0
    select_best: false        # keep the lowest teacher-forced val loss (false: the last epoch; the rollout
                              # error kept falling while that loss rose, chosen on val)
    threads: 1                # torch threads for training, as train_init.threads (predict always runs on 1)
    warmup_steps: 0           # predictions at frame 0 refining the start pose
  grip:
    width: 512               # CNet encoder/decoder width
    latent: 64               # CNet per-frame latent
    cnet_blocks: 1           # residual blocks (Linear-BN-LeakyReLU 0.2) in the encoder and in the decoder
    dropout: 0.3             # after CNet's encoder blocks
    rnet_verts: 256          # CNet-mesh vertices whose exp(-50 d) RNet reads
    rnet_width: 512          # RNet width
    rnet_blocks: 2           # RNet residual blocks
    loss_verts: 256          # vertices of the vertex L1 losses (farthest-point prefix, >= n_field, rnet_verts)
    w_pose: 1.0              # weight: MSE of the 15 joint rotation matrices
    w_field: 1.0             # weight: L1 of the interaction field vs exp(-50 d_gt)
    w_vert: 1.0              # weight: L1 of the vertices (cm)
    w_contact: 1.0           # weight: L1 of the n_field vertices weighted by exp(-50 d_gt) (cm)
    blend_sharpness: 100.0   # RNet target w = sigmoid(blend_sharpness * (blend_distance - min d_gt)), 1/m
    blend_distance: 0.1      # m
    window: 12               # CNet window frames [t-1 .. t+10]; prediction reads position 1
    train_stride: 12         # frames between CNet's training windows
    rnet_stride: 2           # RNet trains on every 2nd train frame
    cnet_epochs: 5
    rnet_epochs: 2
    batch_size: 64           # CNet windows per batch
    rnet_batch_size: 256     # RNet frames per batch
    lr: 0.001                # Adam
    eta_min: 5.0e-5          # cosine decay over each net's epochs down to this
    seed: 0
    threads: 1               # torch intra-op threads, as train_init.threads

size_benchmark:
  # The size-generalization benchmark (a stand-in for the paper's Table 2, InterCap's larger objects):
  # test objects scaled up + large objects, synthesized by raw_mocap's generator, canonicalized with
  # frames / sensor.cube, GEARS and the baselines fitted (fit_mano) and scored as evaluate does.
  # Derived from test objects: report only, never tune on it.
  objects: null             # library objects scaled by each of scales; null: the library's test objects
  scales: [1.5, 2.0]        # uniform factors (> 1), one group each (x1p5, x2)
  large:                    # [base, largest extent in m (0.3-0.6)], group large; base: a library object or primitive:<name>
  - ["primitive:torus_ring", 0.40]
  - ["primitive:cylinder_thin", 0.45]
  - ["primitive:capsule_bar", 0.55]
  - ["primitive:box_long", 0.35]
  takes: 1                  # synthesized sequences per object (16 objects: ~300 CPU-s for the whole stage)
  seed: 0                   # the synthesizer's seed (0: raw_mocap's ten subjects' hands; takes seeded by object name)
  iv_pitch: 0.005           # IV voxel pitch (m), as evaluate
  methods: [grip, manipnet] # baselines scored beside GEARS (each needs models/baselines/<method>.pt)
  workers: 2                # processes: synthesis, frames, cube, features, fit, scoring
  threads: 1                # torch threads per process

# Real captures (stage real_mocap): the MyoDM takes myosuite ships -- real GRAB motion retargeted to its
# MyoHand, 95 right-hand takes at 50 Hz -- with the project's hand fitted per take and contact-repaired
# (model/real_takes.py, model/contact_repair.py), written as GRAB-format data in data/real_mocap/.
real_mocap:
  source: myosuite          # myosuite (the installed package's takes, read in place) | folder (root: MyoHand_<object>_<action>.npz)
  root: null                # the takes' folder when source is folder
  takes: null               # take names (<object>_<action>) to convert; null: every take
  skip_bad: false           # true: a bad take is reported in one line and left out (false: it stops the stage)
  fps: 30.0                 # output rate (the takes' 50 Hz resampled: linear / SLERP)
  fit_iterations: 5         # L-BFGS outer steps of the joint fit (one shape per take)
  betas: 1000.0             # the joint fit's regularizer weights, as fit_mano's (mm^2 energy; model/fit_mano.py)
  pose: 0.01
  smooth: 0.1
  accel: 0.01
  contact_mm: 5.0           # repair: a finger pad this near the surface (or inside) in the joint fit is a contact kept on it
  penetration: 30.0         # repair: weight of each vertex's depth inside the object (mm^2 per vertex and frame)
  contact: 30.0             # repair: weight of a contact pad's distance to the surface (mm^2 per finger and frame)
  repair_steps: 4           # repair: L-BFGS outer steps (0: no repair, the joint fit as is)
  kept_mm: 2.0              # report: a contact is kept when its pad ends within this of the surface
  contact_threshold: 0.003  # m: GRAB contact map (object vertices this near the hand), as the synthesizer's
  workers: 2
  threads: 1

# The real-motion benchmark (stage real_benchmark): every Table 1 method on data/real_mocap's takes of
# the held-out objects, through the dataset's frames / sensor.cube / predict / fit_mano code and the
# evaluate stage's scoring (model/real_benchmark.py). val for choices, test reported.
real_benchmark:
  splits: [val, test]
  methods: [toch, manipnet, grip]  # the Table 1 baselines scored beside GEARS
  iv_pitch: 0.005           # m, as evaluate
  grasp_segments: 120       # grasp comparison: at most this many synthetic training segments (data/frames, origin mocap)
  grasp_stride: 3           # ... every 3rd frame of each (the real takes: every frame)
  workers: 2
  threads: 1
