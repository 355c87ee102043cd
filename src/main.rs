//! `gesticulate`: one binary, a subcommand a role or tool. Everything else lives in the
//! workspace's crates; this file only dispatches.

use clap::{Parser, Subcommand};

mod demo;
mod soak;

#[derive(Parser)]
#[command(
    name = "gesticulate",
    version,
    about = "Talking gestures for a Pepper robot, learned by observation, over shared memory"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    // Roles.
    /// Publish skeletons from a sensor backend (replay, udp, synthetic, camera-pose).
    Skeleton(gesticulate_publishers::cli::SkeletonArgs),
    /// Publish camera frames (opencv, synthetic gloves).
    Camera(gesticulate_publishers::cli::CameraArgs),
    /// Classify glove colours into wrist yaw.
    Hands(gesticulate_retargeter::cli::HandsArgs),
    /// Map skeletons onto Pepper's joints (online, or offline with --input/--output).
    Retarget(gesticulate_retargeter::cli::RetargetArgs),
    /// Serve units of movement from an ONNX generator (or write them with --output).
    Generate(gesticulate_generator::cli::GenerateArgs),
    /// Turn speech requests and poses into robot commands.
    Sink(gesticulate_naoqi_sink::cli::SinkArgs),
    // Tools.
    /// Run the whole pipeline on the embedded default (or a robot with --robot).
    Demo(demo::DemoArgs),
    /// Launch and supervise a graph of nodes from a launch file.
    Run(gesticulate_runtime::cli::RunArgs),
    /// Send a speech request to the sink.
    Say(gesticulate_naoqi_sink::cli::SayArgs),
    /// List the services and nodes alive.
    List(gesticulate_runtime::cli::ListArgs),
    /// Print the messages of a service, one line each.
    Echo(gesticulate_runtime::cli::EchoArgs),
    /// Rate and latency of a service.
    Stats(gesticulate_runtime::cli::StatsArgs),
    /// Record services to MCAP.
    Record(gesticulate_runtime::cli::RecordArgs),
    /// Publish an MCAP recording again.
    Play(gesticulate_runtime::cli::PlayArgs),
    /// Convert a recording of another format into the skeleton CSV.
    Import(gesticulate_publishers::cli::ImportArgs),
    /// Cut recordings into a units-of-movement dataset.
    Dataset(gesticulate_generator::cli::DatasetArgs),
    /// Train the GAN and export it to ONNX.
    Train(gesticulate_generator::cli::TrainArgs),
    /// Compare generated units with held-out real ones.
    Eval(gesticulate_generator::cli::EvalArgs),
    /// Latency and throughput benchmarks.
    Bench(gesticulate_bench::cli::BenchArgs),
    /// The demo graph against a stand-in robot while nodes are killed, with figures.
    Soak(soak::SoakArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    gesticulate_runtime::log::init();
    let result = match cli.command {
        Command::Skeleton(a) => gesticulate_publishers::cli::skeleton(a),
        Command::Camera(a) => gesticulate_publishers::cli::camera(a),
        Command::Hands(a) => gesticulate_retargeter::cli::hands(a),
        Command::Retarget(a) => gesticulate_retargeter::cli::retarget(a),
        Command::Generate(a) => gesticulate_generator::cli::generate(a),
        Command::Sink(a) => gesticulate_naoqi_sink::cli::sink(a),
        Command::Demo(a) => demo::demo(a),
        Command::Run(a) => gesticulate_runtime::cli::run(a),
        Command::Say(a) => gesticulate_naoqi_sink::cli::say(a),
        Command::List(a) => gesticulate_runtime::cli::list(a),
        Command::Echo(a) => gesticulate_runtime::cli::echo(a),
        Command::Stats(a) => gesticulate_runtime::cli::stats(a),
        Command::Record(a) => gesticulate_runtime::cli::record(a),
        Command::Play(a) => gesticulate_runtime::cli::play(a),
        Command::Import(a) => gesticulate_publishers::cli::import(a),
        Command::Dataset(a) => gesticulate_generator::cli::dataset(a),
        Command::Train(a) => gesticulate_generator::cli::train(a),
        Command::Eval(a) => gesticulate_generator::cli::eval(a),
        Command::Bench(a) => gesticulate_bench::cli::bench(a),
        Command::Soak(a) => soak::soak(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line a cause, outermost first: what failed, then why.
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
