extends: nominal
name: nominal_index
# the tool encoder with an index pulse (docs/sensing.md section 5): mode receding
# measures the load-step phase instead of planning on the mean load
sensing: {tool_index: true}
