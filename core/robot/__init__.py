"""Robot arms: URDF kinematics, collision shapes, their sphere covers and exact contact (issue 10)."""
