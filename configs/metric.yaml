# Learned robustness metric: training (paper §VI-C defaults) and the unified metrics (Eq. 5, 6).
training:
  lr: 4.0e-5
  weight_decay: 1.0e-4
  batch_size: 32
  epochs: 200
  patience: 0                     # epochs without a better validation loss before stopping (0 = off:
                                  # at the paper's lr 4e-5 the validation loss is flat for tens of epochs
                                  # on a few hundred rows, and stopping there keeps an untrained net);
                                  # the epoch with the best validation loss is kept either way
  split: [0.8, 0.1, 0.1]          # train / validation / test fractions, seeded
  seed: 0

# Eq. (5): Q̊_mee = Q_max if q̂_c >= q_thres else Q̂_mee.
# Eq. (6): Q̊_pcc = (Q'_max + Q̂_pcc) if q̂_pc >= q'_thres else 0.
# Q_max is a "high robustness" value above every finite label of the task (J); Q'_max an offset
# larger than every clearance (m), so that any partial cage scores above no cage at all.
unified:
  TapePulling:  {q_thres: 0.5, Q_max: 0.2 J, q_thres_pcc: 0.5, Q_max_pcc: 5 cm}
  FishScooping: {q_thres: 0.5, Q_max: 0.3 J, q_thres_pcc: 0.5, Q_max_pcc: 5 cm}
  ScissorsHanging: {q_thres: 0.5, Q_max: 0.2 J, q_thres_pcc: 0.5, Q_max_pcc: 5 cm}

# Per-task overrides of the training keys (lr, weight_decay, epochs, bound_loss, link_positions,
# world_positions); the paper's defaults above hold for the other tasks. Why FishScooping's:
# docs/configs.md ("Training overrides").
tasks:
  FishScooping:
    lr: 2.0e-4
    bound_loss: true          # a label at the range's bound (Q_mee = 0) is missed only by an answer past it
    link_positions: true      # the object's other links' positions in the tool's frame as extra inputs
    world_positions: true     # the tool's and the object's poses relative to the scene (the table, the block: escape.fixtures)
