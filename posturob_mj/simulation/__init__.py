"""The two engines (analytic RK4 and MuJoCo), the trajectory record they return, and their cross-check."""
