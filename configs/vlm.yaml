# The VLM baseline (paper §VII-A "VLM-based baseline", Table I): a vision-language model behind any
# OpenAI-compatible chat-completions endpoint chooses the tool from one drawn image of the scene and a
# text (vlm_prompt.md), answering in the schema vlm_answer.schema.json; the chosen tool is then planned
# as NoRob plans (that tool only, β = 0). What is the paper's and what is ours: docs/vlm.md.

endpoint:
  base_url: null               # e.g. https://api.openai.com/v1 or http://localhost:8000/v1; $TOOLUSE_VLM_BASE_URL wins
  model: null                  # e.g. gpt-5 (the paper's); $TOOLUSE_VLM_MODEL wins
  api_key_env: OPENAI_API_KEY  # the environment variable that holds the key (the key itself never goes in a file)
  timeout: 300 s               # per request; reasoning models take minutes
  retries: 3                   # further attempts after a timeout, a lost connection, HTTP 429 or 5xx
  retry_backoff: 2 s           # wait before the first retry, doubled each time; a Retry-After header (<= 60 s) wins
  response_format: json_schema # json_schema | json_object | none: what the endpoint accepts
  temperature: null            # null: not sent (GPT-5 accepts only its default)
  max_completion_tokens: null  # null: not sent
  image_detail: high           # image_url.detail: high | low | auto

storage:                       # relative to the working directory, like the other commands' logs/
  logs_dir: logs/vlm            # every request and answer, one folder per request
  cache_dir: logs/vlm/cache     # valid answers by a hash of image, prompt, model and run index: replays offline

prompt_file: vlm_prompt.md       # the one template (placeholders filled from the task configs)
answer:
  schema_file: vlm_answer.schema.json
  sum_tolerance: 0.02          # |sum of the confidences - 1| accepted (two-decimal answers round)

image:
  px: [1300, 1500]             # width, height of the PNG sent (OpenAI scales "high" images to <= 768 px short side)
  dpi: 100

runs: 5                        # independent requests per task (the paper's Table I: 5 runs)

# The paper's names of the tools, objects and robots, shown beside our identifiers.
names:
  tools:
    cloth_hanger: Cloth Hanger
    umbrella: Umbrella
    mug_tree: Mugtree
    fish_slice: Fish Slice
    wide_shovel: Wide Shovel
    shovel: Shovel
    coat_hook: Coat Hook
    treble_hook: Treble Hook
    slatwall_hook: Slatwall Hook
  objects:
    tape_roll: Tape Roll
    fish: Fish
    scissors: Scissors
  robots:
    panda: Franka Panda (7-DoF arm, parallel-jaw gripper)
    xarm7_suction: UFactory xArm7 (7-DoF arm) with a suction cup

# Per task: the description sent (the first sentence is the paper's §VII-A wording; the rest states our
# task configs' goal, ${section.key} read from configs/tasks/<task>.yaml) and the image's close-up square.
tasks:
  TapePulling:
    description: >
      A Franka Panda robot pulls a Tape Roll into a reachable region using one of three tools
      (Cloth Hanger, Umbrella, or Mugtree). The roll lies flat on the table, out of the robot's reach
      (its centre starts near x = ${scene.object_start.x} m, y = ${scene.object_start.y} m). The robot
      holds the tool and drags it toward itself (-x) so that the tool pulls the roll along the table.
      The task succeeds when the roll's centre is at x <= ${goal.x_max} and |y| <= ${goal.y_max} (world
      frame), still lying flat.
    closeup: {center: between, half_size: 24 cm}
  FishScooping:
    description: >
      A deformable Fish, modeled as 10 links connected by 9 compliant revolute joints, is scooped from a
      surface near a fixed block using a Fish Slice, Wide Shovel, or Shovel. The fish lies flat on the
      table, its nose just short of the block; the robot holds the tool and moves it in the vertical x-z
      plane (x, height and pitch). The task succeeds when the fish's centre of mass is at least
      ${goal.lift_height} above the table, resting on the tool and no longer touching the table.
    closeup: {center: between, half_size: 34 cm}
  ScissorsHanging:
    description: >
      A pair of articulated Scissors is hung onto a Coat Hook, Treble Hook, or Slatwall Hook. The
      scissors lie on the table; the robot picks them up with its suction cup, carries them to a
      pre-release pose above the hook mounted on the wall, and releases the suction so that the scissors
      drop onto the hook. The task succeeds when the released scissors hang on the hook, at rest, their
      centre of mass at least ${goal.min_height} above the table.
    closeup: {center: tool, half_size: 12 cm}

# Table I of the paper: the VLM's confidence per tool, mean and std over 5 runs.
paper:
  model: GPT-5
  table:
    TapePulling: {mug_tree: [0.13, 0.03], cloth_hanger: [0.41, 0.15], umbrella: [0.46, 0.17]}
    FishScooping: {wide_shovel: [0.22, 0.06], fish_slice: [0.12, 0.04], shovel: [0.66, 0.03]}
    ScissorsHanging: {coat_hook: [0.18, 0.07], treble_hook: [0.64, 0.01], slatwall_hook: [0.18, 0.06]}
