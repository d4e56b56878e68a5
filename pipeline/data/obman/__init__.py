"""ObMan meta files (``obman/{split}/meta/{idx:08d}.pkl``, one static grasp per file).

- :mod:`.meta_format`: the file's keys and layout, ObMan's joint order and camera frame;
- :mod:`.camera`: the random Blender camera and intrinsics our synthetic files are rendered with;
- :mod:`.hand_fit`: the hand's global pose recovered from its joints (the reader's Kabsch fit);
- :mod:`.meta_writer`: writing a synthetic file from a static grasp;
- :mod:`.meta_reader`: reading a real or synthetic file into a one-frame record.
"""
