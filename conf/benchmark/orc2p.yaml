# OR-C2P closed vocabularies (paper section IV-A). Slot order is the caption order
# (wild_drive.batch.SLOTS). "none" marks an absent obstacle in the obstacle slots.
vocab:
  weather: [sunny, cloudy, rainy, snowy, foggy]
  illumination: [bright_light, daylight, twilight, darkness]
  availability: [clear, partially_blocked, blocked]
  free_space: [front, front_left, front_right, left, right]
  terrain: [dirt, gravel, grass, mud, sand, snow, rock]
  difficulty: [easy, moderate, hard, impassable]
  obstacle: [none, vehicle, pedestrian, animal, rock, tree, pole, building, unknown]
  obstacle_direction: [none, front, front_left, front_right, left, right]
  obstacle_distance: [none, near, mid, far]
  action: [go_straight, turn_left, turn_right, stop]

# Q&A templates, one question and one answer per task (wild_drive.batch.TASKS order). An answer
# names its slots as {slot}; every slot of SLOTS appears in exactly one answer. The caption is the
# five answers in TASKS order joined by `caption_separator`. Underscored values are written with
# `underscore_as` (" ": "front left") and parse back to the canonical value (front_left).
# Rendering and parsing: wild_drive.build.qa.
questions:
  weather: "What are the weather and the illumination?"
  drivable: "Is the drivable area clear, and where is the free space?"
  terrain: "What is the terrain ahead, and how hard is it to traverse?"
  obstacle: "Which obstacle affects the vehicle, in which direction and at what distance?"
  suggestion: "What should the vehicle do next?"
answers:
  weather: "Weather: {weather}, illumination: {illumination}."
  drivable: "Drivable area: {availability}, free space: {free_space}."
  terrain: "Terrain: {terrain}, difficulty: {difficulty}."
  obstacle: "Obstacle: {obstacle}, direction: {obstacle_direction}, distance: {obstacle_distance}."
  suggestion: "Suggestion: {action}."
caption_separator: " "
underscore_as: " "
