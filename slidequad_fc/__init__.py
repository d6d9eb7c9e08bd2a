"""The flight code: what runs on the vehicle's processor, free of any runtime.

Owns the airframe's mass properties, the estimator (EKF), the cascade (position -> attitude -> mixer
and arm servos), the commander and navigation, the mission store and executor, and the parameters.

Pure: no sockets, threads, processes or clocks (time arrives as an integer-microsecond argument), and
no protocol library; the MAVLink numbering of mission items is written out once, in its own module.
May import: nothing of `firmware_sim` or `gcs_scripts` (`tests/test_architecture.py` checks).
"""
