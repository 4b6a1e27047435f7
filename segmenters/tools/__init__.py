"""The segmenters package's tools: programs that make data, fit, train and benchmark segmenters.
Unlike the library (the backends and the interface), tools may import the simulator.

    python -m segmenters.tools.bench              # mask quality against ground truth (results/segmentation.md)
    python -m segmenters.tools.hsv_fit            # how well the hsv parameters fit A-C renders
    python -m segmenters.tools.fastsam_train      # fastsam's weights and prompt scorer, on A-C renders
    python -m segmenters.tools.grounded_train     # grounded's sim backend, on A-C renders
    python -m segmenters.tools.grounded_boxmask   # the box-to-mask ways on ground-truth boxes
    python -m segmenters.tools.grounded_unseen    # ways of aligning phrasings never trained on

``segmenters.tools.renders`` makes the rendered states (with ground truth) they all use.
"""
