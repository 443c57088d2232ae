"""The paper's experiments (Q1 pose accuracy, Q2 stability cost, Q3 GD vs CEM)."""
