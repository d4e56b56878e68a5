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
