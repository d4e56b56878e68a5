# Settings of every stage, grouped by stage. A stage depends only on the keys it reads.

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
  # where the MoCap comes from: synthetic (generated, the default) | grab (your GRAB copy)
  source: synthetic
  root: data/raw_mocap    # with source: grab, the GRAB root (holding grab/ and tools/)
  skip_bad: false         # true: report a bad file and go on with the rest

objects:
  source: grab            # grab (from myosuite; primitives if absent) | primitives | folder
  folder: null            # a folder of ply/obj/stl meshes (metres) when source is folder
  sample_points: 8192     # dense surface sample per object, for the sensors
  seed: 0

raw_mocap:
  seed: 0
  sequences_per_train_object: 8
  sequences_per_heldout_object: 4
  subjects: 10
  left_fraction: 0.33
  release_fraction: 0.5
  workers: 2
  objects: null           # null: every library object; or a list of names
  grid_pitch: 0.003       # signed-distance grid (m) used while synthesizing
  retries: 2              # a sequence whose grasp search failed tries again with this many other seeds

static_grasps:
  seed: 0
  grasps_per_object: 6
  splits: [train]         # held-out objects stay unseen
  subjects: 10
  left_fraction: 0.33
  workers: 2
  grid_pitch: 0.003
