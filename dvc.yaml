stages:
  data_sources:
    cmd: python -m stages.data_sources
    always_changed: true
    deps:
    - stages/data_sources.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/source_fingerprint.py
    - pipeline/errors.py
    - pipeline/params.py
    - stages/__init__.py
    - stages/stage.py
    params:
    - data.source
    - data.root
    - data.smplx_model_dir
    - objects.source
    - objects.folder
    - obman_seqs.source
    - obman_seqs.root
    - obman_seqs.shapenet_root
    outs:
    - data/sources
  hand_model:
    cmd: python -m stages.hand_model
    deps:
    - stages/hand_model.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/rotations.py
    - pipeline/hand/__init__.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/measure.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/hand/open_hand/__init__.py
    - pipeline/hand/open_hand/build.py
    - pipeline/hand/open_hand/design.py
    - pipeline/hand/open_hand/export.py
    - pipeline/hand/open_hand/rig.py
    - pipeline/hand/open_hand/shape_space.py
    - pipeline/hand/open_hand/surface.py
    - pipeline/hand/pose_space.py
    - pipeline/hand/render.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    params:
    - hand_model
    outs:
    - data/hand/open_hand_right.pkl
    - plots/open_hand_right.png
    metrics:
    - metrics/hand_model.json:
        cache: false
  objects:
    cmd: python -m stages.objects
    deps:
    - stages/objects.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/splits.py
    - pipeline/errors.py
    - pipeline/params.py
    - stages/__init__.py
    - stages/stage.py
    - data/sources/objects.json
    params:
    - objects
    outs:
    - data/objects
  raw_mocap:
    cmd: python -m stages.raw_mocap
    deps:
    - stages/raw_mocap.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/grab.py
    - pipeline/data/intercap/__init__.py
    - pipeline/data/intercap/layout.py
    - pipeline/data/intercap/res_arrays.py
    - pipeline/data/intercap/sequence.py
    - pipeline/data/intercap/smplx_hand.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/splits.py
    - pipeline/data/synth/__init__.py
    - pipeline/data/synth/grasps.py
    - pipeline/data/synth/mocap.py
    - pipeline/data/synth/sequences.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/rotations.py
    - pipeline/hand/__init__.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/hand/pose_space.py
    - pipeline/hand/rigid.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/objects
    - ${hand.model_path}
    - data/sources/mocap.json
    params:
    - parallel
    - data
    - hand.model_path
    - raw_mocap
    outs:
    - data/raw_mocap
    metrics:
    - metrics/raw_mocap.json:
        cache: false
  static_grasps:
    cmd: python -m stages.static_grasps
    deps:
    - stages/static_grasps.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/obman/__init__.py
    - pipeline/data/obman/camera.py
    - pipeline/data/obman/meta_format.py
    - pipeline/data/obman/meta_writer.py
    - pipeline/data/records.py
    - pipeline/data/splits.py
    - pipeline/data/synth/__init__.py
    - pipeline/data/synth/grasps.py
    - pipeline/data/synth/mocap.py
    - pipeline/data/synth/sequences.py
    - pipeline/data/synth/static.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/rotations.py
    - pipeline/hand/__init__.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/hand/pose_space.py
    - pipeline/hand/rigid.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/objects
    - ${hand.model_path}
    params:
    - parallel
    - hand.model_path
    - static_grasps
    outs:
    - data/static_grasps
    metrics:
    - metrics/static_grasps.json:
        cache: false
  obman_seqs:
    cmd: python -m stages.obman_seqs
    deps:
    - stages/obman_seqs.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/obman/__init__.py
    - pipeline/data/obman/hand_fit.py
    - pipeline/data/obman/meta_format.py
    - pipeline/data/obman/meta_reader.py
    - pipeline/data/records.py
    - pipeline/data/splits.py
    - pipeline/data/synth/__init__.py
    - pipeline/data/synth/obman_seqs.py
    - pipeline/errors.py
    - pipeline/evaluation/__init__.py
    - pipeline/evaluation/collision.py
    - pipeline/evaluation/inside.py
    - pipeline/evaluation/metrics.py
    - pipeline/evaluation/seal.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/kabsch.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/rotations.py
    - pipeline/hand/__init__.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/hand/rigid.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/static_grasps
    - data/raw_mocap
    - ${hand.model_path}
    - data/sources/obman.json
    params:
    - parallel
    - obman_seqs
    - hand.model_path
    outs:
    - data/obman_seqs
    metrics:
    - metrics/obman_seqs.json:
        cache: false
  frames:
    cmd: python -m stages.frames
    deps:
    - stages/frames.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/frames_build.py
    - pipeline/data/grab.py
    - pipeline/data/intercap/__init__.py
    - pipeline/data/intercap/layout.py
    - pipeline/data/intercap/res_arrays.py
    - pipeline/data/intercap/sequence.py
    - pipeline/data/intercap/smplx_hand.py
    - pipeline/data/mesh_file.py
    - pipeline/data/records.py
    - pipeline/data/splits.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/raw_mocap
    - data/obman_seqs
    - ${hand.model_path}
    - data/sources/mocap.json
    params:
    - parallel
    - data
    - hand.model_path
    - frames
    outs:
    - data/frames
    metrics:
    - metrics/frames.json:
        cache: false
  cube:
    cmd: python -m stages.cube
    deps:
    - stages/cube.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/splits.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/ik.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/frames
    - ${hand.model_path}
    params:
    - parallel
    - hand.model_path
    - sensor.cube
    outs:
    - data/cube
    metrics:
    - metrics/cube.json:
        cache: false
  train_init:
    cmd: python -m stages.train_init
    deps:
    - stages/train_init.py
    - model/__init__.py
    - model/dataset.py
    - model/device.py
    - model/disp_net.py
    - model/distributed.py
    - model/init_net.py
    - model/losses.py
    - model/model_inputs.py
    - model/model_io.py
    - model/pointnet.py
    - model/profiles.py
    - model/train.py
    - model/training.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/splits.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/ik.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/frames
    - data/cube
    - ${hand.model_path}
    params:
    - hand.model_path
    - train_init
    outs:
    - models/init.pt
    metrics:
    - metrics/train_init.json:
        cache: false
    - dvclive/train_init/metrics.json:
        cache: false
    plots:
    - dvclive/train_init/plots/metrics:
        x: step
        cache: false
  init_joints:
    cmd: python -m stages.init_joints
    deps:
    - stages/init_joints.py
    - model/__init__.py
    - model/dataset.py
    - model/device.py
    - model/disp_net.py
    - model/distributed.py
    - model/init_joints.py
    - model/init_net.py
    - model/losses.py
    - model/model_inputs.py
    - model/model_io.py
    - model/pointnet.py
    - model/profiles.py
    - model/train.py
    - model/training.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/splits.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/ik.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - models/init.pt
    - data/frames
    - data/cube
    params:
    - init_joints
    - train_init
    outs:
    - data/init_joints
    metrics:
    - metrics/init_joints.json:
        cache: false
  sphere:
    cmd: python -m stages.sphere
    deps:
    - stages/sphere.py
    - model/__init__.py
    - model/disp_net.py
    - model/pointnet.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/splits.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/ik.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/frames
    - data/cube/objects.parquet
    - data/init_joints
    - ${hand.model_path}
    params:
    - parallel
    - hand.model_path
    - sensor.sphere
    outs:
    - data/sphere
    metrics:
    - metrics/sphere.json:
        cache: false
  train_disp:
    cmd: python -m stages.train_disp
    deps:
    - stages/train_disp.py
    - model/__init__.py
    - model/dataset.py
    - model/device.py
    - model/disp_net.py
    - model/distributed.py
    - model/init_net.py
    - model/losses.py
    - model/model_inputs.py
    - model/model_io.py
    - model/pointnet.py
    - model/profiles.py
    - model/train.py
    - model/training.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/splits.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/ik.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/frames
    - data/cube
    - data/sphere
    - ${hand.model_path}
    params:
    - hand.model_path
    - train_disp
    outs:
    - models/disp.pt
    metrics:
    - metrics/train_disp.json:
        cache: false
    - dvclive/train_disp/metrics.json:
        cache: false
    plots:
    - dvclive/train_disp/plots/metrics:
        x: step
        cache: false
  predict:
    cmd: python -m stages.predict
    deps:
    - stages/predict.py
    - model/__init__.py
    - model/baseline.py
    - model/dataset.py
    - model/device.py
    - model/disp_net.py
    - model/fit_mano.py
    - model/inference_params.py
    - model/init_net.py
    - model/model_inputs.py
    - model/model_io.py
    - model/network_runners.py
    - model/pointnet.py
    - model/predictions.py
    - model/predictor.py
    - model/sensor_inputs.py
    - model/trained_predictor.py
    - model/trajectory.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/splits.py
    - pipeline/data/user_files.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/distance_grid.py
    - pipeline/geometry/kabsch.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/ik.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - models/init.pt
    - models/disp.pt
    - data/frames
    - data/cube
    - ${hand.model_path}
    params:
    - hand.model_path
    - frames.fps
    - sensor.cube
    - sensor.sphere
    - train_init.cube_points
    - predict
    outs:
    - data/predictions
    metrics:
    - metrics/predict.json:
        cache: false
  fit_mano:
    cmd: python -m stages.fit_mano
    deps:
    - stages/fit_mano.py
    - model/__init__.py
    - model/baseline.py
    - model/dataset.py
    - model/device.py
    - model/disp_net.py
    - model/fit_mano.py
    - model/inference_params.py
    - model/init_net.py
    - model/model_inputs.py
    - model/network_runners.py
    - model/pointnet.py
    - model/predictions.py
    - model/predictor.py
    - model/sensor_inputs.py
    - model/trajectory.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/splits.py
    - pipeline/data/user_files.py
    - pipeline/errors.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/distance_grid.py
    - pipeline/geometry/kabsch.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/ik.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/predictions
    - data/frames
    - ${hand.model_path}
    params:
    - parallel
    - hand.model_path
    - fit_mano
    outs:
    - data/fits
    metrics:
    - metrics/fit_mano.json:
        cache: false
  baseline_features:
    foreach: &id001
    - toch
    - manipnet
    - grip
    do:
      cmd: python -m stages.baseline_features ${item}
      deps:
      - stages/baseline_features.py
      - model/__init__.py
      - model/baseline.py
      - model/baselines/__init__.py
      - model/baselines/common.py
      - model/baselines/grip.py
      - model/baselines/grip_features.py
      - model/baselines/grip_net.py
      - model/baselines/manipnet.py
      - model/baselines/manipnet_features.py
      - model/baselines/manipnet_net.py
      - model/baselines/runs.py
      - model/baselines/settings.py
      - model/baselines/toch.py
      - model/baselines/toch_field.py
      - model/baselines/toch_fit.py
      - model/baselines/toch_net.py
      - model/dataset.py
      - model/device.py
      - model/disp_net.py
      - model/distributed.py
      - model/fit_mano.py
      - model/inference_params.py
      - model/init_net.py
      - model/model_inputs.py
      - model/model_io.py
      - model/network_runners.py
      - model/pointnet.py
      - model/predictions.py
      - model/predictor.py
      - model/sensor_inputs.py
      - model/train.py
      - model/trajectory.py
      - pipeline/__init__.py
      - pipeline/atomic.py
      - pipeline/data/__init__.py
      - pipeline/data/feature_cache.py
      - pipeline/data/frames.py
      - pipeline/data/grab.py
      - pipeline/data/mesh_file.py
      - pipeline/data/objects.py
      - pipeline/data/records.py
      - pipeline/data/sensor_cache.py
      - pipeline/data/splits.py
      - pipeline/data/user_files.py
      - pipeline/errors.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/distance_grid.py
      - pipeline/geometry/kabsch.py
      - pipeline/geometry/mirror.py
      - pipeline/geometry/object_field.py
      - pipeline/geometry/object_frame.py
      - pipeline/geometry/resample.py
      - pipeline/geometry/rotations.py
      - pipeline/geometry/sensors.py
      - pipeline/geometry/trajectory_feature.py
      - pipeline/hand/__init__.py
      - pipeline/hand/ik.py
      - pipeline/hand/joints.py
      - pipeline/hand/kinematic_tree.py
      - pipeline/hand/layer.py
      - pipeline/hand/lbs.py
      - pipeline/hand/mirror.py
      - pipeline/hand/model_file.py
      - pipeline/parallel.py
      - pipeline/params.py
      - pipeline/safe_pickle.py
      - stages/__init__.py
      - stages/stage.py
      - data/frames
      - data/cube/objects.parquet
      - ${hand.model_path}
      params:
      - parallel
      - hand.model_path
      - baseline_features.workers
      - baseline_features.${item}
      outs:
      - data/baseline_features/${item}
      metrics:
      - metrics/baseline_features/${item}.json:
          cache: false
  train_baseline:
    foreach: *id001
    do:
      cmd: python -m stages.train_baseline ${item}
      deps:
      - stages/train_baseline.py
      - model/__init__.py
      - model/baseline.py
      - model/baselines/__init__.py
      - model/baselines/common.py
      - model/baselines/grip.py
      - model/baselines/grip_features.py
      - model/baselines/grip_net.py
      - model/baselines/manipnet.py
      - model/baselines/manipnet_features.py
      - model/baselines/manipnet_net.py
      - model/baselines/settings.py
      - model/baselines/toch.py
      - model/baselines/toch_field.py
      - model/baselines/toch_fit.py
      - model/baselines/toch_net.py
      - model/dataset.py
      - model/device.py
      - model/disp_net.py
      - model/distributed.py
      - model/fit_mano.py
      - model/inference_params.py
      - model/init_net.py
      - model/model_inputs.py
      - model/model_io.py
      - model/network_runners.py
      - model/pointnet.py
      - model/predictions.py
      - model/predictor.py
      - model/sensor_inputs.py
      - model/train.py
      - model/trajectory.py
      - pipeline/__init__.py
      - pipeline/atomic.py
      - pipeline/data/__init__.py
      - pipeline/data/feature_cache.py
      - pipeline/data/frames.py
      - pipeline/data/grab.py
      - pipeline/data/mesh_file.py
      - pipeline/data/objects.py
      - pipeline/data/records.py
      - pipeline/data/sensor_cache.py
      - pipeline/data/splits.py
      - pipeline/data/user_files.py
      - pipeline/errors.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/distance_grid.py
      - pipeline/geometry/kabsch.py
      - pipeline/geometry/mirror.py
      - pipeline/geometry/object_field.py
      - pipeline/geometry/object_frame.py
      - pipeline/geometry/resample.py
      - pipeline/geometry/rotations.py
      - pipeline/geometry/sensors.py
      - pipeline/geometry/trajectory_feature.py
      - pipeline/hand/__init__.py
      - pipeline/hand/ik.py
      - pipeline/hand/joints.py
      - pipeline/hand/kinematic_tree.py
      - pipeline/hand/layer.py
      - pipeline/hand/lbs.py
      - pipeline/hand/mirror.py
      - pipeline/hand/model_file.py
      - pipeline/parallel.py
      - pipeline/params.py
      - pipeline/safe_pickle.py
      - stages/__init__.py
      - stages/stage.py
      - data/frames
      - data/cube/objects.parquet
      - data/baseline_features/${item}
      - ${hand.model_path}
      params:
      - hand.model_path
      - baseline_features.${item}
      - baselines.${item}
      outs:
      - models/baselines/${item}.pt
      metrics:
      - metrics/train_baseline/${item}.json:
          cache: false
      plots:
      - dvclive/baselines/${item}:
          x: step
          cache: false
  predict_baseline:
    foreach: *id001
    do:
      cmd: python -m stages.predict_baseline ${item}
      deps:
      - stages/predict_baseline.py
      - model/__init__.py
      - model/baseline.py
      - model/baselines/__init__.py
      - model/baselines/common.py
      - model/baselines/grip.py
      - model/baselines/grip_features.py
      - model/baselines/grip_net.py
      - model/baselines/manipnet.py
      - model/baselines/manipnet_features.py
      - model/baselines/manipnet_net.py
      - model/baselines/runs.py
      - model/baselines/settings.py
      - model/baselines/toch.py
      - model/baselines/toch_field.py
      - model/baselines/toch_fit.py
      - model/baselines/toch_net.py
      - model/dataset.py
      - model/device.py
      - model/disp_net.py
      - model/distributed.py
      - model/fit_mano.py
      - model/inference_params.py
      - model/init_net.py
      - model/model_inputs.py
      - model/model_io.py
      - model/network_runners.py
      - model/pointnet.py
      - model/predictions.py
      - model/predictor.py
      - model/sensor_inputs.py
      - model/train.py
      - model/trajectory.py
      - pipeline/__init__.py
      - pipeline/atomic.py
      - pipeline/data/__init__.py
      - pipeline/data/feature_cache.py
      - pipeline/data/frames.py
      - pipeline/data/grab.py
      - pipeline/data/mesh_file.py
      - pipeline/data/objects.py
      - pipeline/data/records.py
      - pipeline/data/sensor_cache.py
      - pipeline/data/splits.py
      - pipeline/data/user_files.py
      - pipeline/errors.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/distance_grid.py
      - pipeline/geometry/kabsch.py
      - pipeline/geometry/mirror.py
      - pipeline/geometry/object_field.py
      - pipeline/geometry/object_frame.py
      - pipeline/geometry/resample.py
      - pipeline/geometry/rotations.py
      - pipeline/geometry/sensors.py
      - pipeline/geometry/trajectory_feature.py
      - pipeline/hand/__init__.py
      - pipeline/hand/ik.py
      - pipeline/hand/joints.py
      - pipeline/hand/kinematic_tree.py
      - pipeline/hand/layer.py
      - pipeline/hand/lbs.py
      - pipeline/hand/mirror.py
      - pipeline/hand/model_file.py
      - pipeline/parallel.py
      - pipeline/params.py
      - pipeline/safe_pickle.py
      - stages/__init__.py
      - stages/stage.py
      - data/frames
      - data/cube/objects.parquet
      - data/baseline_features/${item}
      - models/baselines/${item}.pt
      - ${hand.model_path}
      params:
      - hand.model_path
      - predict.splits
      - baseline_features.${item}
      - baselines.${item}
      outs:
      - data/baseline_predictions/${item}
      metrics:
      - metrics/predict_baseline/${item}.json:
          cache: false
  fit_baseline:
    foreach: *id001
    do:
      cmd: python -m stages.fit_baseline ${item}
      deps:
      - stages/fit_baseline.py
      - model/__init__.py
      - model/baseline.py
      - model/baselines/__init__.py
      - model/baselines/common.py
      - model/dataset.py
      - model/device.py
      - model/disp_net.py
      - model/fit_mano.py
      - model/inference_params.py
      - model/init_net.py
      - model/model_inputs.py
      - model/model_io.py
      - model/network_runners.py
      - model/pointnet.py
      - model/predictions.py
      - model/predictor.py
      - model/sensor_inputs.py
      - model/trajectory.py
      - pipeline/__init__.py
      - pipeline/atomic.py
      - pipeline/data/__init__.py
      - pipeline/data/feature_cache.py
      - pipeline/data/frames.py
      - pipeline/data/grab.py
      - pipeline/data/mesh_file.py
      - pipeline/data/objects.py
      - pipeline/data/records.py
      - pipeline/data/sensor_cache.py
      - pipeline/data/splits.py
      - pipeline/data/user_files.py
      - pipeline/errors.py
      - pipeline/geometry/__init__.py
      - pipeline/geometry/distance_grid.py
      - pipeline/geometry/kabsch.py
      - pipeline/geometry/mirror.py
      - pipeline/geometry/object_field.py
      - pipeline/geometry/object_frame.py
      - pipeline/geometry/resample.py
      - pipeline/geometry/rotations.py
      - pipeline/geometry/sensors.py
      - pipeline/geometry/trajectory_feature.py
      - pipeline/hand/__init__.py
      - pipeline/hand/ik.py
      - pipeline/hand/joints.py
      - pipeline/hand/kinematic_tree.py
      - pipeline/hand/layer.py
      - pipeline/hand/lbs.py
      - pipeline/hand/mirror.py
      - pipeline/hand/model_file.py
      - pipeline/parallel.py
      - pipeline/params.py
      - pipeline/safe_pickle.py
      - stages/__init__.py
      - stages/stage.py
      - data/baseline_predictions/${item}
      - data/frames
      - ${hand.model_path}
      params:
      - parallel
      - hand.model_path
      - fit_mano
      outs:
      - data/baseline_fits/${item}
      metrics:
      - metrics/fit_baseline/${item}.json:
          cache: false
  evaluate:
    cmd: python -m stages.evaluate
    deps:
    - stages/evaluate.py
    - model/__init__.py
    - model/baseline.py
    - model/baselines/__init__.py
    - model/baselines/common.py
    - model/clips.py
    - model/dataset.py
    - model/device.py
    - model/disp_net.py
    - model/fit_mano.py
    - model/inference_params.py
    - model/init_net.py
    - model/model_inputs.py
    - model/model_io.py
    - model/network_runners.py
    - model/pointnet.py
    - model/predictions.py
    - model/predictor.py
    - model/scoring.py
    - model/segment_renders.py
    - model/sensor_inputs.py
    - model/trajectory.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/splits.py
    - pipeline/data/user_files.py
    - pipeline/errors.py
    - pipeline/evaluation/__init__.py
    - pipeline/evaluation/collision.py
    - pipeline/evaluation/inside.py
    - pipeline/evaluation/metrics.py
    - pipeline/evaluation/seal.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/distance_grid.py
    - pipeline/geometry/kabsch.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/ik.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/hand/render.py
    - pipeline/hand/video.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - data/fits
    - data/baseline_fits/toch
    - data/baseline_fits/manipnet
    - data/baseline_fits/grip
    - data/frames
    - ${hand.model_path}
    params:
    - parallel
    - hand.model_path
    - evaluate
    outs:
    - plots/predict
    - reports/segment_scores.json:
        cache: false
    metrics:
    - metrics/eval.json:
        cache: false
  tables:
    cmd: python -m stages.tables
    deps:
    - stages/tables.py
    - model/__init__.py
    - model/ablations.py
    - model/baseline.py
    - model/baselines/__init__.py
    - model/baselines/common.py
    - model/dataset.py
    - model/device.py
    - model/disp_net.py
    - model/fit_mano.py
    - model/inference_params.py
    - model/init_net.py
    - model/model_inputs.py
    - model/model_io.py
    - model/network_runners.py
    - model/pointnet.py
    - model/predictions.py
    - model/predictor.py
    - model/report_tables.py
    - model/scoring.py
    - model/sensor_inputs.py
    - model/trajectory.py
    - pipeline/__init__.py
    - pipeline/atomic.py
    - pipeline/data/__init__.py
    - pipeline/data/feature_cache.py
    - pipeline/data/frames.py
    - pipeline/data/grab.py
    - pipeline/data/mesh_file.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/splits.py
    - pipeline/data/user_files.py
    - pipeline/errors.py
    - pipeline/evaluation/__init__.py
    - pipeline/evaluation/collision.py
    - pipeline/evaluation/inside.py
    - pipeline/evaluation/metrics.py
    - pipeline/evaluation/seal.py
    - pipeline/geometry/__init__.py
    - pipeline/geometry/distance_grid.py
    - pipeline/geometry/kabsch.py
    - pipeline/geometry/mirror.py
    - pipeline/geometry/object_field.py
    - pipeline/geometry/object_frame.py
    - pipeline/geometry/resample.py
    - pipeline/geometry/rotations.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/trajectory_feature.py
    - pipeline/hand/__init__.py
    - pipeline/hand/ik.py
    - pipeline/hand/joints.py
    - pipeline/hand/kinematic_tree.py
    - pipeline/hand/layer.py
    - pipeline/hand/lbs.py
    - pipeline/hand/mirror.py
    - pipeline/hand/model_file.py
    - pipeline/parallel.py
    - pipeline/params.py
    - pipeline/safe_pickle.py
    - stages/__init__.py
    - stages/stage.py
    - metrics/eval.json
    - reports/segment_scores.json
    - reports/ablations
    params:
    - train_init
    - train_disp
    - predict
    - fit_mano
    - baseline_features
    - baselines
    outs:
    - reports/tables.md:
        cache: false
    - reports/plots:
        cache: false
