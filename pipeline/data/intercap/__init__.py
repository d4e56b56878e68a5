"""InterCap sequences: ``<root>/Res/{sub:02d}/{obj:02d}/Seg_k/res.pkl``.

- :mod:`.layout`: the folder layout, the object names and meshes;
- :mod:`.res_arrays`: reading a ``res.pkl`` into per-frame arrays;
- :mod:`.smplx_hand`: the SMPL-X model and the hand (wrist rotation, joints) posed from it;
- :mod:`.sequence`: one sequence as a :class:`pipeline.data.records.SequenceRecord`.
"""
