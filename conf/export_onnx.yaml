# tools/export_onnx.py: python tools/export_onnx.py checkpoint=PATH [out=FILE]
defaults:
  - _self_
  - override hydra/job_logging: disabled   # no export_onnx.log in the working folder
checkpoint: ???
out: null              # default: policy.onnx beside the checkpoint
check_batches: [1, 64]
hydra:
  run:
    dir: .             # writes nothing of Hydra's own next to the checkpoint
  output_subdir: null
