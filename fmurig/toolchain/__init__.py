"""The FMU toolchain: building the FMUs (`build`), packing the systems (`pack`) and
checking them the way other FMI hosts load them (`conformance`, with the plain C host
`fmi_host`). The FMUs' own runtime — the Slave base class and the status shim — is
`fmurig.fmu`, which the FMUs carry."""
