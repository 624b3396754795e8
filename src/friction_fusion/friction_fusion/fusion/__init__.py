"""Per-particle friction-potential fusion (paper section 2.3, eq. 15-17). NumPy/SciPy only.

- :mod:`.kalman`: the per-particle scalar Kalman filter of each road type's mu (eq. 15, 16).
- :mod:`.mixture`: the Gaussian-mixture posterior over particles, its moments and quantile (eq. 17).
- :mod:`.alignment`: the stamp-alignment rule between the 100 Hz tyre and 20 Hz road streams.
- :mod:`.fusion`: the composed core, shared by the live node and the offline pipeline.
- :mod:`.params`: parameters with their defaults and checks.
- :mod:`.node` (``fusion_node``) and :mod:`.graph` (``friction_fusion graph``): the ROS 2 shells,
  the only modules here that import rclpy (importing this package does not).
"""
from .fusion import FrictionFusion, FusionPipeline
from .params import FusionParameters

__all__ = ['FrictionFusion', 'FusionPipeline', 'FusionParameters']
