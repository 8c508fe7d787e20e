# tools/bench_render.py: the depth cameras' render under each ray-tracer launch (sim.render), timed on
# the same worlds and state; the first variant is the reference the others' depths must equal.
defaults:
  - config
  - _self_

bench_render:
  steps: 30             # random-action policy steps before the renders
  renders: 20           # timed renders per variant
  variants:
    pixel_priority: {order: pixel_priority, tile: [8, 8], block_dim: 64}
    view_priority: {order: view_priority, tile: [8, 8], block_dim: 64}
    tiled_8x8: {order: tiled, tile: [8, 8], block_dim: 64}
    tiled_16x8: {order: tiled, tile: [16, 8], block_dim: 128}
    tiled_4x4: {order: tiled, tile: [4, 4], block_dim: 64}
    view_priority_128: {order: view_priority, tile: [8, 8], block_dim: 128}
  only: null            # names of the variants to time, in this order (null = all)
  out: null
