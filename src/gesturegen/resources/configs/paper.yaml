# The paper's values (AQ-GT-A, section 4.3): batch 190, lr 2e-5, regression weight 20, GAN
# weight 2, S = 15 fps, N = 30, M = 4, hidden 500, dropout +0.05 every 25 epochs up to 0.3,
# the annotated corpus sampled as 1 of 5 samples.
# Encoders: none. The paper feeds BERT word vectors and wav2vec 2.0 speech features; this config
# uses learned word embeddings and the project's own audio features (log-mel, pitch, energy,
# onsets, the VQ_A audio codec) only, so it runs without any pretrained model.
# paper_pretrained.yaml is the same with the offline stand-ins: the Whisper tiny.en encoder for
# wav2vec 2.0 and MiniLM (a BERT-family model) for BERT (docs/decisions.md).
name: paper
data:
  fps: 15
  seed_frames: 4
  gen_frames: 30
  stride: 8
  annotated_ratio: 0.2
  speech_encoder_path: ""  # no pretrained speech encoder
  text_encoder_path: ""  # no pretrained text encoder
generator:
  hidden: 500
  dropout: 0.1
  heads: 5
  first_transformer_layers: 2
  transformer_layers: 5
  first_gru_layers: 1
  gru_layers: 4
  label_drop_prob: 0.25
  # not in the paper: an independent per-group drop that trains partial timelines
  label_group_drop_prob: 0.15
loss:
  regression: 20.0
  gan: 2.0
  penalty_k: 2.0
  penalty_p: 6.0
train:
  generator: {epochs: 500, batch_size: 190, lr: 2.0e-5, patience: 30}
  dropout_step: 0.05
  dropout_every: 25
  dropout_max: 0.3
