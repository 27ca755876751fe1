// colours.js: readable colours per label class (phase and phrase fixed, the rest spread
// around the hue circle) and the figure colours of versions A, B and the ground truth.

const FIXED = {
  phase: {
    prep: '#f2c14e',
    stroke: '#ff6b4a',
    retr: '#5fb3ff',
    'post.hold': '#b48cf2',
    'pre.hold': '#d6b8ff',
  },
  phrase: {
    beat: '#ffa94d',
    iconic: '#3dd6c6',
    deictic: '#ff6b8b',
    'iconic-deictic': '#9ae66e',
    discourse: '#c9a7ff',
    move: '#8fb3d9',
    'iconic-beat': '#ffd166',
    'iconic-deictic-beat': '#7ee0a1',
  },
};

export const NONE_COLOUR = '#5b6472';

export const FIGURE = {
  a: 0x4da3ff,
  b: 0xff9a3c,
  gt: 0xc8ccd2,
};

/** The vocabulary family of a group: "phase_right" -> "phase". */
export function family(groupName) {
  return groupName.replace(/_(left|right)$/, '');
}

/** CSS colour of `value` in `group` (an info.groups entry). */
export function valueColour(group, value) {
  if (!group || value === 'none') return NONE_COLOUR;
  if (group.kind === 'float') {
    const v = Math.max(0, Math.min(1, Number(value) || 0));
    return `hsl(200, 70%, ${30 + 40 * v}%)`;
  }
  const fixed = FIXED[family(group.name)]?.[value];
  if (fixed) return fixed;
  const i = group.classes.findIndex((c) => c.name === value);
  if (i < 0) return '#9aa4b1';
  const hue = (i * 137.508 + family(group.name).length * 47) % 360;
  return `hsl(${hue.toFixed(0)}, 62%, 64%)`;
}
