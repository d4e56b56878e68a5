stages:
  hand_model:
    cmd: python -m stages.hand_model
    deps:
    - stages/hand_model.py
    - pipeline/hand
    - pipeline/geometry/rotations.py
    - pipeline/atomic.py
    - pipeline/safe_pickle.py
    - pipeline/params.py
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
    - pipeline/data/objects.py
    - pipeline/data/splits.py
    params:
    - objects
    outs:
    - data/objects
  raw_mocap:
    cmd: python -m stages.raw_mocap
    deps:
    - stages/raw_mocap.py
    - data/objects
    - ${hand.model_path}
    - pipeline/data/grab.py
    - pipeline/data/objects.py
    - pipeline/data/records.py
    - pipeline/data/synth/grasps.py
    - pipeline/data/synth/sequences.py
    - pipeline/data/synth/mocap.py
    - pipeline/parallel.py
    - pipeline/geometry/object_field.py
    - pipeline/hand
    params:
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
    - data/objects
    - ${hand.model_path}
    - pipeline/data/obman.py
    - pipeline/data/objects.py
    - pipeline/data/synth/grasps.py
    - pipeline/data/synth/static.py
    - pipeline/data/synth/mocap.py
    - pipeline/parallel.py
    - pipeline/geometry/object_field.py
    - pipeline/hand
    params:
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
    - data/static_grasps
    - data/raw_mocap
    - ${hand.model_path}
    - pipeline/data/synth/obman_seqs.py
    - pipeline/data/obman.py
    - pipeline/data/grab.py
    - pipeline/data/splits.py
    - pipeline/evaluation
    - pipeline/geometry/object_field.py
    - pipeline/geometry/rotations.py
    - pipeline/parallel.py
    - pipeline/atomic.py
    - pipeline/hand
    params:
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
    - data/raw_mocap
    - data/obman_seqs
    - ${hand.model_path}
    - pipeline/data/frames.py
    - pipeline/data/frames_build.py
    - pipeline/data/feature_cache.py
    - pipeline/data/grab.py
    - pipeline/data/intercap.py
    - pipeline/data/records.py
    - pipeline/geometry/sensors.py
    - pipeline/geometry/rotations.py
    - pipeline/hand
    - pipeline/parallel.py
    params:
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
    - data/frames
    - ${hand.model_path}
    - pipeline/data/sensor_cache.py
    - pipeline/data/feature_cache.py
    - pipeline/geometry/sensors.py
    - pipeline/parallel.py
    params:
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
    - data/frames
    - data/cube
    - model/training.py
    - model/train.py
    - model/dataset.py
    - model/init_net.py
    - model/pointnet.py
    - model/losses.py
    - model/profiles.py
    - model/model_io.py
    - pipeline/data/feature_cache.py
    - pipeline/geometry/sensors.py
    params:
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
    - models/init.pt
    - data/frames
    - data/cube
    - model/init_joints.py
    - model/training.py
    - model/train.py
    - model/dataset.py
    - model/init_net.py
    - model/pointnet.py
    - model/model_io.py
    - pipeline/data/feature_cache.py
    - pipeline/geometry/sensors.py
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
    - data/frames
    - data/cube/objects.parquet
    - data/init_joints
    - ${hand.model_path}
    - pipeline/data/sensor_cache.py
    - pipeline/data/feature_cache.py
    - pipeline/geometry/sensors.py
    - pipeline/hand
    - pipeline/parallel.py
    - model/disp_net.py
    params:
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
    - data/frames
    - data/cube
    - data/sphere
    - ${hand.model_path}
    - model/training.py
    - model/train.py
    - model/dataset.py
    - model/disp_net.py
    - model/pointnet.py
    - model/losses.py
    - model/profiles.py
    - model/model_io.py
    - pipeline/data/feature_cache.py
    - pipeline/data/sensor_cache.py
    - pipeline/geometry/sensors.py
    - pipeline/hand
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
    - models/init.pt
    - models/disp.pt
    - data/frames
    - data/cube
    - ${hand.model_path}
    - model/inference.py
    - model/predictions.py
    - model/init_net.py
    - model/disp_net.py
    - model/pointnet.py
    - model/model_io.py
    - pipeline/data/frames.py
    - pipeline/data/sensor_cache.py
    - pipeline/data/feature_cache.py
    - pipeline/geometry/sensors.py
    - pipeline/hand
    params:
    - hand.model_path
    - frames.fps
    - sensor.cube
    - sensor.sphere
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
    - data/predictions
    - data/frames
    - ${hand.model_path}
    - model/fit_mano.py
    - model/predictions.py
    - model/inference.py
    - pipeline/geometry/distance_grid.py
    - pipeline/geometry/object_field.py
    - pipeline/hand
    - pipeline/parallel.py
    params:
    - hand.model_path
    - fit_mano
    outs:
    - data/fits
    metrics:
    - metrics/fit_mano.json:
        cache: false
  evaluate:
    cmd: python -m stages.evaluate
    deps:
    - stages/evaluate.py
    - data/fits
    - data/frames
    - ${hand.model_path}
    - model/scoring.py
    - model/predictions.py
    - pipeline/evaluation
    - pipeline/hand
    - pipeline/parallel.py
    params:
    - hand.model_path
    - evaluate
    outs:
    - plots/predict
    metrics:
    - metrics/eval.json:
        cache: false
