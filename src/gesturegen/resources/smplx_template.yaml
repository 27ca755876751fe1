# Approximate SMPL-X rest skeleton (55 joints: body, jaw, eyes, 15 finger joints per hand).
# The real SMPL-X body model is licensed and not shipped: these joint locations are an
# approximation of the neutral model's regressed rest joints (metres, y up, facing +z, T-pose),
# with hand joints placed from typical adult proportions. Forward kinematics on this skeleton
# gives joint positions that are APPROXIMATE (bone lengths and the body shape `betas` of the
# real model are not reproduced); after mapping to the 53-joint layout every bone is reboned to
# the project's template lengths anyway, so only bone directions matter downstream.
# Joint order and parents follow SMPL-X (poses (T, 165) = 55 joints x 3 axis-angle values).
units: metre
up: y
forward: z
joints:
  - {name: pelvis, parent: -1, rest: [-0.0022, -0.2408, 0.0286]}
  - {name: left_hip, parent: 0, rest: [0.0586, -0.3226, 0.0291]}
  - {name: right_hip, parent: 0, rest: [-0.0603, -0.3309, 0.0214]}
  - {name: spine1, parent: 0, rest: [0.0044, -0.1140, 0.0015]}
  - {name: left_knee, parent: 1, rest: [0.1045, -0.7116, 0.0150]}
  - {name: right_knee, parent: 2, rest: [-0.1070, -0.7195, 0.0117]}
  - {name: spine2, parent: 3, rest: [0.0018, 0.0201, 0.0024]}
  - {name: left_ankle, parent: 4, rest: [0.0877, -1.1105, -0.0421]}
  - {name: right_ankle, parent: 5, rest: [-0.0892, -1.1212, -0.0422]}
  - {name: spine3, parent: 6, rest: [0.0023, 0.0744, 0.0294]}
  - {name: left_foot, parent: 7, rest: [0.1188, -1.1700, 0.0783]}
  - {name: right_foot, parent: 8, rest: [-0.1193, -1.1770, 0.0827]}
  - {name: neck, parent: 9, rest: [-0.0025, 0.2889, -0.0080]}
  - {name: left_collar, parent: 9, rest: [0.0777, 0.1909, -0.0026]}
  - {name: right_collar, parent: 9, rest: [-0.0781, 0.1892, -0.0064]}
  - {name: head, parent: 12, rest: [0.0049, 0.3543, 0.0513]}
  - {name: left_shoulder, parent: 13, rest: [0.1729, 0.2287, -0.0144]}
  - {name: right_shoulder, parent: 14, rest: [-0.1733, 0.2259, -0.0191]}
  - {name: left_elbow, parent: 16, rest: [0.4299, 0.2137, -0.0365]}
  - {name: right_elbow, parent: 17, rest: [-0.4310, 0.2131, -0.0405]}
  - {name: left_wrist, parent: 18, rest: [0.6908, 0.2210, -0.0426]}
  - {name: right_wrist, parent: 19, rest: [-0.6931, 0.2211, -0.0447]}
  - {name: jaw, parent: 15, rest: [0.0030, 0.3300, 0.0450]}
  - {name: left_eye_smplhf, parent: 15, rest: [0.0320, 0.4200, 0.1000]}
  - {name: right_eye_smplhf, parent: 15, rest: [-0.0320, 0.4200, 0.1000]}
  - {name: left_index1, parent: 20, rest: [0.7828, 0.2250, -0.0186]}
  - {name: left_index2, parent: 25, rest: [0.8188, 0.2230, -0.0166]}
  - {name: left_index3, parent: 26, rest: [0.8408, 0.2210, -0.0156]}
  - {name: left_middle1, parent: 20, rest: [0.7858, 0.2250, -0.0396]}
  - {name: left_middle2, parent: 28, rest: [0.8258, 0.2230, -0.0396]}
  - {name: left_middle3, parent: 29, rest: [0.8508, 0.2210, -0.0396]}
  - {name: left_pinky1, parent: 20, rest: [0.7688, 0.2170, -0.0776]}
  - {name: left_pinky2, parent: 31, rest: [0.7948, 0.2150, -0.0816]}
  - {name: left_pinky3, parent: 32, rest: [0.8128, 0.2130, -0.0836]}
  - {name: left_ring1, parent: 20, rest: [0.7788, 0.2210, -0.0596]}
  - {name: left_ring2, parent: 34, rest: [0.8138, 0.2190, -0.0616]}
  - {name: left_ring3, parent: 35, rest: [0.8368, 0.2170, -0.0626]}
  - {name: left_thumb1, parent: 20, rest: [0.7168, 0.2110, -0.0166]}
  - {name: left_thumb2, parent: 37, rest: [0.7428, 0.2050, 0.0034]}
  - {name: left_thumb3, parent: 38, rest: [0.7678, 0.2010, 0.0174]}
  - {name: right_index1, parent: 21, rest: [-0.7851, 0.2251, -0.0207]}
  - {name: right_index2, parent: 40, rest: [-0.8211, 0.2231, -0.0187]}
  - {name: right_index3, parent: 41, rest: [-0.8431, 0.2211, -0.0177]}
  - {name: right_middle1, parent: 21, rest: [-0.7881, 0.2251, -0.0417]}
  - {name: right_middle2, parent: 43, rest: [-0.8281, 0.2231, -0.0417]}
  - {name: right_middle3, parent: 44, rest: [-0.8531, 0.2211, -0.0417]}
  - {name: right_pinky1, parent: 21, rest: [-0.7711, 0.2171, -0.0797]}
  - {name: right_pinky2, parent: 46, rest: [-0.7971, 0.2151, -0.0837]}
  - {name: right_pinky3, parent: 47, rest: [-0.8151, 0.2131, -0.0857]}
  - {name: right_ring1, parent: 21, rest: [-0.7811, 0.2211, -0.0617]}
  - {name: right_ring2, parent: 49, rest: [-0.8161, 0.2191, -0.0637]}
  - {name: right_ring3, parent: 50, rest: [-0.8391, 0.2171, -0.0647]}
  - {name: right_thumb1, parent: 21, rest: [-0.7191, 0.2111, -0.0187]}
  - {name: right_thumb2, parent: 52, rest: [-0.7451, 0.2051, 0.0013]}
  - {name: right_thumb3, parent: 53, rest: [-0.7701, 0.2011, 0.0153]}
