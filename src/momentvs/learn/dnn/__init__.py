"""The pose DNN of thesis ch. 5: inputs (eq. 5.4), the numpy model, training (torch), the
thesis' tables of evaluation, MAP refinement with the exact moment model, Optuna tuning."""
