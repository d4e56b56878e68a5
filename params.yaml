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
