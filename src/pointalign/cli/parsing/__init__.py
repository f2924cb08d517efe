"""What the commands share before they run: option sections and types, the E57, out-of-core and stdio
options, the help in sections, the checks of inputs."""
