fn main() {
    orchestrator::commands::main();
}
