"""Servo experiments of thesis 5.6 above the servo layer: single runs built from options,
the A-E comparison, Monte-Carlo, gain tuning and reports."""
