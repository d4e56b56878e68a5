"""Real GRAB captures that myosuite ships retargeted to its MyoHand (``myosuite/envs/myo/myodm/data``):
reading the takes (:mod:`.takes`) and the MyoHand's forward kinematics to the 21 MANO-order
joints (:mod:`.kinematics`). The hand fit and its contact repair are the ``real_mocap``
stage's (``model.contact_repair``); this package only reads and poses."""
