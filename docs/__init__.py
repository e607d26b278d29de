"""The documentation pages, installed with the package as data: `spinsail docs TOPIC` prints one."""
