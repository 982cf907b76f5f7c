"""Controllers of the ankle and hip torques, their sampled loop and linear forms, and stability margins."""
