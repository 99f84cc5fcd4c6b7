"""The models fmurig ships as FMUs: the plants and sensors (`fmurig.models.plants`) and the control laws
(`fmurig.models.controllers`), plain modules with their FMU classes. They import only the standard
library and `fmurig.fmu`, which each FMU carries."""
