"""A learned feed-forward image-to-3D model of our own, and the generic ONNX method adapter.

- ``data``: the procedural training split (disjoint from the benchmark set), cached on disk; ``blobs``: the
  smooth superquadric unions a set may mix in (``DataConfig.blob_fraction``);
- ``model`` / ``train`` (torch, training only): a CNN encoder + 3D transposed-conv occupancy decoder
  with an elevation head, trained on the CPU and exported to ONNX with a training record
  (``make train-base``);
- ``pifu_data`` / ``pifu_model`` / ``pifu_train`` (torch, training only): a pixel-aligned implicit model
  (image features sampled at projected 3D query points, PIFu-style) on the same procedural views
  (``make train-pifu``);
- ``depth_data`` / ``depth_model`` / ``depth_train`` (torch, training only): a two-depth silhouette model (a U-Net
  predicting each crop pixel's near and far surface depth; ``depth_carve`` cuts the silhouette cone to them)
  on the same views (``make train-depth``);
- ``preprocess``, ``onnx_spec``, ``onnx_method`` (onnxruntime only): the ``onnx`` method (any model
  declared by a TOML spec), ``occnet-procedural-ours``, ``pifu-procedural-ours`` and
  ``depthhull-procedural-ours`` (the shipped instances, ``weights/``).

Nothing here imports torch at run time.
"""
