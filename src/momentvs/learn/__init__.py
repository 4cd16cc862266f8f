"""Learned features: :mod:`.dnn` (the pose DNN of thesis ch. 5) and :mod:`.function` (the
function features of thesis ch. 4). Torch is imported only to train."""
