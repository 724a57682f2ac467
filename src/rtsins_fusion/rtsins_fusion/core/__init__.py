"""ROS-free fusion core: the method of Thalmann & Neuner (2024), "F-eq" below.

Modules, one job each: ``frames`` (rotations, l-frame, units), ``strapdown`` (F-eq 2),
``filter`` (batched error-state EKF, F-eq 3-7, A3), ``observations`` (F-eq 9-17),
``testing`` (F-eq 18-20, B5-B14), ``tip`` (F-eq C15-C16, leveling), ``alignment``
(static leveling and yaw from the motion), ``simulation`` (the paper's scenario),
``config``, ``types`` and ``pipeline`` (what the ROS node drives).
"""
