"""The evaluation stage: the DriveMRP metric, reports and plots (to come)."""
