# Smoke / test configuration: every stage trains on the demo corpus in a few minutes on 2 CPU
# cores. Same architecture as paper.yaml, narrow widths.
# With the pretrained encoders of paper_pretrained.yaml: the bundled Whisper tiny.en encoder
# (extra asr) and MiniLM (extra text), the finger head with few-group timelines (docs/
# decisions.md, "Hand shape: a finger head"), the control term, the mirror shares and the
# aligner inputs below.
# Otherwise identical to tiny.yaml.
name: tiny_pretrained
# Half the samples come from the annotated corpus (the paper: 1 of 5), so that label control
# is learned from the small demo corpus within minutes.
data: {annotated_ratio: 0.5, speech_encoder_path: whisper-tiny.en, text_encoder_path: default}
codec: {channels: 32, res_channels: 16, n_res_blocks: 1, codebook_size: 64, code_dim: 4,
        top_tokens: 4, bottom_tokens: 8}
audio_codec: {channels: 16, res_channels: 8, n_res_blocks: 1, codebook_size: 32, code_dim: 4,
              strides: [10, 10, 5]}
apn: {embed_dim: 8, hidden: 16, head_hidden: 32, dropout: 0.1}
critic: {channels: 32, res_channels: 16, n_blocks: 2, label_hidden: 16, head_hidden: 32}
embedder: {latent: 16, channels: [16, 32, 32], norm_groups: 4, fc_hidden: 64, decoder_hidden: 32,
           decoder_layers: 1}
# the recogniser scores control; 32 channels underfit the form groups (decisions: Recogniser ceiling)
recognizer: {channels: 64, res_channels: 64, n_blocks: 4}
generator:
  hidden: 64
  heads: 4
  first_transformer_layers: 1
  transformer_layers: 1
  first_gru_layers: 1
  gru_layers: 1
  ff_mult: 2
  seed_dim: 16
  onset_dim: 32
  onset_channels: 16
  audio_codec_dim: 16
  text_dim: 32
  speaker_dim: 8
  label_group_dim: 8
  label_dim: 32
  apn_dim: 16
  speaker_proj_dim: 16
  speaker_channels: 16
  label_group_drop_prob: 0.15  # per (sample, group); trains partial timelines
  # half the samples name only k of the 17 groups (k uniform): a user's timeline, in distribution
  label_few_groups_prob: 0.5
  # the distal finger bones in each hand's own frame from a fitted shape library (decisions:
  # "Hand shape: a finger head"); without it the requested hand shape never reaches the fingers
  finger_head: true
  # the head also sets the palm (hand-wrist link, first bones: thumb abduction, knuckle spread)
  # from its library, turns the palm frame from the practice / phrase / position requests, and
  # forms a shape over its preparation (decisions: "The palm carries the hand shape")
  finger_head_palm: true
  hand_turn: true
  finger_ramp: true
  # the label embedding goes straight into the temporal aligner, and the aligner's residual
  # reads the features beside the codec latents: the tiny codec cannot carry a stroke's path
  # (decisions: "The codec's resolution: strokes do not get through")
  label_skip: true
  direct_residual: true
loss:
  hand_shape: 20.0  # the finger head's bones are judged in the hand frame
  # a second recogniser (the guide) reads motion generated under edited label tables, and its
  # cross-entropy against the edit trains the generator (decisions: "A control term")
  control: 8.0
  # the same edited generations: each requested extent / wrist distance class asks for its
  # training mean of the wrist's path size / distance from the body (decisions: "The arm
  # follows extent and wrist distance: a form term")
  form: 20.0
  # the codec also places the joints in metres: without it the codec's own latents of a
  # stroke keep a fifth of its speed (decisions: "A codec that places the wrist")
  codec_position: 1000.0
  # each requested gesture position asks for its training mean of the wrist's place relative
  # to the body (decisions: "The palm carries the hand shape"); 20 cost phase and handedness
  form_place: 3.0
train:
  mirror_prob: 0.25  # generator: a quarter of the samples mirrored, as the unknown speaker (docs/decisions.md, "Mirror share at the demo budget")
  mirror_unlabelled_prob: 0.5  # half of the unannotated clips' samples (docs/decisions.md, "Mirroring the unannotated samples")
  codec: {epochs: 6, batch_size: 64, lr: 2.0e-3, patience: 0, checkpoint_every: 200}
  apn: {epochs: 4, batch_size: 64, lr: 2.0e-3, patience: 0, checkpoint_every: 200}
  embedder: {epochs: 6, batch_size: 64, lr: 2.0e-3, patience: 0, checkpoint_every: 200}
  recognizer: {epochs: 40, batch_size: 64, lr: 2.0e-3, patience: 0, checkpoint_every: 400}
  generator: {epochs: 24, batch_size: 32, lr: 1.0e-3, patience: 0, checkpoint_every: 200}
  gan_warmup_epochs: 16
  dropout_every: 8
