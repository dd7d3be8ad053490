"""The chain itself: skeleton configs, the ``Skeleton`` module, batched FK, rotations and
motion quantities (angular velocity)."""
