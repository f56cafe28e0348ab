//! The command line, parsed by hand to keep the crate's dependencies lean.

use std::path::PathBuf;
use std::time::Duration;

use bevy_reach::bench_report::BenchBackend;
use bevy_reach::collision::DepthSettings;
use bevy_reach::planner::{PlannerConfig, PlannerMode};

pub const USAGE: &str = "\
usage: reach-bench [options] SCENE.json...

Plans each armbench-scene/1 file's reach (its arm, start posture and goal, in the file's
frame) for every backend x step size x mode, repeated --runs times, and prints a table like
Liu & Badler's Table 1 plus success, checks, IK solves, path lengths and the worst exact
clearance of the executed motion (negative = penetration).

options:
  --backend LIST     collision backends, comma-separated: exact, depth   [exact,depth]
  --step LIST        workspace step sizes in metres, comma-separated
                     [the improved planner's default step]
  --mode LIST        planner modes, comma-separated: paper, improved     [paper,improved]
  --runs N           timed repetitions per case                          [10]
  --warmup N         untimed repetitions before them                     [1]
  --resolution N     depth-map resolution, pixels per side               [100]
  --fov DEG          depth camera field of view, degrees                 [45]
  --setback M        depth camera set-back behind each joint, metres     [0.04]
                     (half of the blind-zone fix; the other half, a reverse view
                     per link, is always on: see DepthSettings)
  --time-limit MS    planner time limit, milliseconds        [the mode's default]
  --node-budget N    planner node budget                     [the mode's default]
  --no-smoothing     hand over the search's path as found: no shortcuts, no
                     relaxation (the search alone, timed as VAMP's and OMPL's
                     planning times leave their simplification out)
  --json FILE        write one JSON object per scene x backend x step x mode
                     (a scene that fails to load: {\"scene\": PATH, \"error\": ...})
  --markdown FILE    write the tables as Markdown (for docs/performance.md)
  --paths DIR        write each case's first executed motion, sampled at most
                     0.01 rad apart, as DIR/<scene>_<backend>_<mode>_<step>.json
  --paper-tasks      also run the paper's Task A and Task B on the 30k-triangle desk
                     (assets/scenes) at step sizes 0.015 and 0.025, with a 5 s time
                     limit unless --time-limit is given (the paper's planner had none)
  -h, --help         this text

exit status: 0 when the benchmark ran (unloadable scenes are reported and skipped),
1 when no scene could be loaded or an output could not be written, 2 for a bad
command line.
";

/// A backend named on the command line; its settings come from the other options.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendName {
    Exact,
    Depth,
}

impl BackendName {
    pub fn settings(&self, args: &Args) -> BenchBackend {
        match self {
            Self::Exact => BenchBackend::Exact,
            Self::Depth => BenchBackend::Depth(args.depth),
        }
    }
}

/// Everything a run needs.
#[derive(Clone, Debug, PartialEq)]
pub struct Args {
    pub scenes: Vec<PathBuf>,
    pub backends: Vec<BackendName>,
    pub steps: Vec<f64>,
    pub modes: Vec<PlannerMode>,
    pub runs: usize,
    pub warmup: usize,
    pub depth: DepthSettings,
    pub time_limit: Option<Duration>,
    pub node_budget: Option<usize>,
    pub no_smoothing: bool,
    pub json: Option<PathBuf>,
    pub paths: Option<PathBuf>,
    pub markdown: Option<PathBuf>,
    pub paper_tasks: bool,
}

/// What the command line asks for.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    Help,
    Run(Box<Args>),
}

fn list<T>(value: &str, one: impl Fn(&str) -> Result<T, String>) -> Result<Vec<T>, String> {
    let items = value
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(one)
        .collect::<Result<Vec<T>, String>>()?;
    if items.is_empty() {
        Err(format!("empty list `{value}`"))
    } else {
        Ok(items)
    }
}

fn number<T: std::str::FromStr>(option: &str, value: &str) -> Result<T, String> {
    value
        .parse()
        .map_err(|_| format!("{option}: `{value}` is not a valid number"))
}

fn positive(option: &str, value: &str) -> Result<f64, String> {
    let v: f64 = number(option, value)?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{option}: `{value}` must be a positive number"))
    }
}

/// Parses the arguments after the program name.
pub fn parse(argv: impl IntoIterator<Item = String>) -> Result<Command, String> {
    let mut args = Args {
        scenes: Vec::new(),
        backends: vec![BackendName::Exact, BackendName::Depth],
        steps: vec![PlannerConfig::improved().step_size],
        modes: vec![PlannerMode::Paper, PlannerMode::Improved],
        runs: 10,
        warmup: 1,
        depth: DepthSettings::default(),
        time_limit: None,
        node_budget: None,
        no_smoothing: false,
        json: None,
        paths: None,
        markdown: None,
        paper_tasks: false,
    };
    let argv: Vec<String> = argv.into_iter().collect();
    if argv
        .iter()
        .take_while(|a| *a != "--")
        .any(|a| a == "-h" || a == "--help")
    {
        return Ok(Command::Help);
    }
    let mut argv = argv.into_iter();
    let mut only_files = false;
    while let Some(arg) = argv.next() {
        if only_files || !arg.starts_with('-') || arg == "-" {
            args.scenes.push(PathBuf::from(arg));
            continue;
        }
        let (option, inline) = match arg.split_once('=') {
            Some((o, v)) if o.starts_with("--") => (o.to_string(), Some(v.to_string())),
            _ => (arg.clone(), None),
        };
        let flag = |inline: &Option<String>| match inline {
            Some(_) => Err(format!("{option} takes no value")),
            None => Ok(()),
        };
        match option.as_str() {
            "--" => only_files = true,
            "--paper-tasks" => {
                flag(&inline)?;
                args.paper_tasks = true;
            }
            "--no-smoothing" => {
                flag(&inline)?;
                args.no_smoothing = true;
            }
            _ => {
                let value = match inline {
                    Some(v) => v,
                    None => argv
                        .next()
                        .ok_or_else(|| format!("{option} needs a value"))?,
                };
                let o = option.as_str();
                match o {
                    "--backend" | "--backends" => {
                        args.backends = list(&value, |s| match s {
                            "exact" => Ok(BackendName::Exact),
                            "depth" => Ok(BackendName::Depth),
                            "gpu" => Err("--backend: the gpu backend is not available in \
                                          reach-bench yet"
                                .to_string()),
                            _ => Err(format!("--backend: unknown backend `{s}` (exact, depth)")),
                        })?;
                    }
                    "--step" | "--steps" => args.steps = list(&value, |s| positive(o, s))?,
                    "--mode" | "--modes" => {
                        args.modes = list(&value, |s| match s {
                            "paper" => Ok(PlannerMode::Paper),
                            "improved" => Ok(PlannerMode::Improved),
                            _ => Err(format!("--mode: unknown mode `{s}` (paper, improved)")),
                        })?;
                    }
                    "--runs" => {
                        args.runs = number(o, &value)?;
                        if args.runs == 0 {
                            return Err("--runs must be at least 1".to_string());
                        }
                    }
                    "--warmup" => args.warmup = number(o, &value)?,
                    "--resolution" => {
                        args.depth.resolution = number(o, &value)?;
                        if !(8..=4096).contains(&args.depth.resolution) {
                            return Err(format!("--resolution: `{value}` is not in 8..=4096"));
                        }
                    }
                    "--fov" => {
                        let deg = positive(o, &value)?;
                        if deg >= 180.0 {
                            return Err(format!("--fov: `{value}` degrees must be below 180"));
                        }
                        args.depth.fov = deg.to_radians() as f32;
                    }
                    "--setback" => {
                        let m: f64 = number(o, &value)?;
                        if !(m.is_finite() && m >= 0.0) {
                            return Err(format!("--setback: `{value}` must be ≥ 0"));
                        }
                        args.depth.camera_setback = m as f32;
                    }
                    "--time-limit" => {
                        args.time_limit = Some(Duration::from_secs_f64(positive(o, &value)? / 1e3));
                    }
                    "--node-budget" => args.node_budget = Some(number(o, &value)?),
                    "--json" => args.json = Some(PathBuf::from(value)),
                    "--paths" => args.paths = Some(PathBuf::from(value)),
                    "--markdown" => args.markdown = Some(PathBuf::from(value)),
                    _ => return Err(format!("unknown option `{option}`")),
                }
            }
        }
    }
    if args.scenes.is_empty() && !args.paper_tasks {
        return Err("no scene files given (and no --paper-tasks)".to_string());
    }
    Ok(Command::Run(Box::new(args)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(args: &[&str]) -> Result<Args, String> {
        match parse(args.iter().map(|s| s.to_string()))? {
            Command::Run(a) => Ok(*a),
            Command::Help => Err("help".to_string()),
        }
    }

    #[test]
    fn defaults_are_both_backends_both_modes_and_the_improved_step() {
        let a = run(&["s.json"]).unwrap();
        assert_eq!(a.scenes, vec![PathBuf::from("s.json")]);
        assert_eq!(a.backends, vec![BackendName::Exact, BackendName::Depth]);
        assert_eq!(a.modes, vec![PlannerMode::Paper, PlannerMode::Improved]);
        assert_eq!(a.steps, vec![PlannerConfig::improved().step_size]);
        assert_eq!(a.depth, DepthSettings::default());
        assert!(a.runs >= 1 && a.json.is_none() && a.paths.is_none() && !a.paper_tasks);
        assert!(!a.no_smoothing);
    }

    #[test]
    fn lists_values_and_inline_values_are_read() {
        let a = run(&[
            "--backend=depth",
            "--step",
            "0.015,0.025",
            "--mode",
            "paper",
            "--runs",
            "3",
            "--resolution",
            "64",
            "--fov=60",
            "--setback",
            "0.02",
            "--time-limit",
            "50",
            "--node-budget",
            "900",
            "--no-smoothing",
            "--json",
            "o.json",
            "--paths",
            "p",
            "--markdown",
            "m.md",
            "a.json",
            "--paper-tasks",
            "b.json",
        ])
        .unwrap();
        assert_eq!(a.backends, vec![BackendName::Depth]);
        assert_eq!(a.steps, vec![0.015, 0.025]);
        assert_eq!(a.modes, vec![PlannerMode::Paper]);
        assert_eq!(a.runs, 3);
        assert_eq!(a.depth.resolution, 64);
        assert!((a.depth.fov - 60f32.to_radians()).abs() < 1e-6);
        assert!((a.depth.camera_setback - 0.02).abs() < 1e-7);
        assert_eq!(a.time_limit, Some(Duration::from_millis(50)));
        assert_eq!(a.node_budget, Some(900));
        assert!(a.no_smoothing);
        assert_eq!(a.json, Some(PathBuf::from("o.json")));
        assert_eq!(a.paths, Some(PathBuf::from("p")));
        assert_eq!(a.markdown, Some(PathBuf::from("m.md")));
        assert!(a.paper_tasks);
        assert_eq!(
            a.scenes,
            vec![PathBuf::from("a.json"), PathBuf::from("b.json")]
        );
    }

    #[test]
    fn paper_tasks_alone_need_no_scene_files() {
        assert!(run(&["--paper-tasks"]).unwrap().scenes.is_empty());
    }

    #[test]
    fn bad_command_lines_are_errors_not_panics() {
        for bad in [
            &[][..],
            &["--runs", "0", "s.json"],
            &["--runs", "s.json"],
            &["--step", "0", "s.json"],
            &["--step", "nan", "s.json"],
            &["--step", ",", "s.json"],
            &["--backend", "gpu", "s.json"],
            &["--mode", "fast", "s.json"],
            &["--fov", "200", "s.json"],
            &["--resolution", "2", "s.json"],
            &["--paper-tasks=yes"],
            &["--no-smoothing=1", "s.json"],
            &["--json"],
            &["--what", "s.json"],
        ] {
            assert!(run(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn help_wins_over_everything_else() {
        assert_eq!(
            parse(["--runs", "0", "-h"].map(String::from)),
            Ok(Command::Help)
        );
    }
}
