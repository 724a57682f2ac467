"""Calibration suite for the smart pole (Thalmann, Zechner & Neuner 2020, "C-eq" numbers).

ROS-free: accelerometer triad models (C-eq 1-5) by Gauss-Helmert adjustment (C-eq 11-12),
IMU-to-pole mounting (C-eq 13-16), leveling and tilt compensation (C-eq 6-10), variance-based
sensitivity (C-eq 17-20), pose design (C-eq 21-22, Algorithm A1) and IMU noise by Allan
deviation. ``cli.py`` is the ``smartpole-calibrate`` front end, ``study.py`` the reproduction.
"""
