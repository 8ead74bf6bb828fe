//! The shipped scale-out recipes (deploy/), tested as far as a machine with no container
//! engine and no cluster allows: the YAML parses and has the structure its engine needs, the
//! shard counts agree, the shell entry point and the Slurm script run here with the engine's
//! variables set by hand and produce the right shard. Building the image and applying the
//! manifest need podman/docker and a cluster: not done here, and said so in docs/campaigns.md.

use std::path::{Path, PathBuf};
use std::process::Command;
use yaml_rust2::{Yaml, YamlLoader};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn yaml(rel: &str) -> Vec<Yaml> {
    let text = std::fs::read_to_string(repo().join(rel)).unwrap();
    YamlLoader::load_from_str(&text).unwrap_or_else(|e| panic!("{rel}: not YAML: {e}"))
}

fn env_value<'a>(container: &'a Yaml, name: &str) -> Option<&'a str> {
    container["env"]
        .as_vec()?
        .iter()
        .find(|e| e["name"].as_str() == Some(name))
        .and_then(|e| e["value"].as_str())
}

#[test]
fn kubernetes_indexed_job_is_well_formed() {
    let docs = yaml("deploy/kubernetes/campaign-job.yaml");
    let job = docs
        .iter()
        .find(|d| d["kind"].as_str() == Some("Job"))
        .expect("a Job");
    let pvc = docs
        .iter()
        .find(|d| d["kind"].as_str() == Some("PersistentVolumeClaim"))
        .expect("a volume for the shards");
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    let spec = &job["spec"];
    assert_eq!(
        spec["completionMode"].as_str(),
        Some("Indexed"),
        "JOB_COMPLETION_INDEX needs an Indexed Job"
    );
    let completions = spec["completions"].as_i64().unwrap();
    assert_eq!(spec["parallelism"].as_i64(), Some(completions));
    let pod = &spec["template"]["spec"];
    assert_eq!(pod["restartPolicy"].as_str(), Some("Never"));
    let c = &pod["containers"][0];
    let shards: i64 = env_value(c, "SHARDS").unwrap().parse().unwrap();
    assert_eq!(shards, completions, "SHARDS must equal completions");
    let campaign = env_value(c, "CAMPAIGN").unwrap();
    assert!(repo().join(campaign).exists(), "{campaign} is shipped");
    let claim = pod["volumes"][0]["persistentVolumeClaim"]["claimName"].as_str();
    assert_eq!(claim, pvc["metadata"]["name"].as_str());
    assert_eq!(
        c["volumeMounts"][0]["mountPath"].as_str(),
        env_value(c, "OUT")
    );
    let merge = yaml("deploy/kubernetes/campaign-merge.yaml");
    let args = merge[0]["spec"]["template"]["spec"]["containers"][0]["args"][0]
        .as_str()
        .unwrap();
    assert!(
        args.contains("dct-bench merge /results/merged /results/shard-*"),
        "{args}"
    );
}

#[test]
fn github_matrix_workflow_is_well_formed() {
    let w = &yaml("deploy/github/campaign.yml")[0];
    let shards = w["env"]["SHARDS"].as_i64().unwrap();
    let shard = &w["jobs"]["shard"];
    let matrix = shard["strategy"]["matrix"]["shard"].as_vec().unwrap();
    let values: Vec<i64> = matrix.iter().map(|v| v.as_i64().unwrap()).collect();
    assert_eq!(
        values,
        (0..shards).collect::<Vec<_>>(),
        "one job per shard, 0-based"
    );
    assert_eq!(
        shard["env"]["DCT_SHARD_INDEX"].as_str(),
        Some("${{ matrix.shard }}")
    );
    let merge = &w["jobs"]["merge"];
    assert_eq!(merge["needs"].as_str(), Some("shard"));
    let steps = merge["steps"].as_vec().unwrap();
    assert!(steps.iter().any(|s| s["run"]
        .as_str()
        .is_some_and(|r| r.contains("dct-bench merge"))));
    assert!(
        !repo().join(".github/workflows/campaign.yml").exists(),
        "shipped, not enabled here"
    );
}

#[test]
fn containerfile_ships_the_entry_point_and_configs() {
    let c = std::fs::read_to_string(repo().join("deploy/Containerfile")).unwrap();
    for needed in [
        "COPY bench-configs",
        "COPY deploy/shard-entrypoint.sh /usr/local/bin/shard-entrypoint.sh",
        "ENTRYPOINT [\"/usr/local/bin/shard-entrypoint.sh\"]",
        "--bin dct-bench",
    ] {
        assert!(c.contains(needed), "Containerfile lacks `{needed}`");
    }
}

fn tiny_campaign(dir: &Path) -> PathBuf {
    let path = dir.join("tiny.toml");
    let runup = repo().join("bench-configs/scenarios/runup_a.toml");
    std::fs::write(
        &path,
        format!("name = \"tiny\"\nscenarios = [{runup:?}]\n[set]\nduration_s = 0.05\n[[axes]]\npath = \"tcu.crossing_time_s\"\nvalues = [0.2, 0.3, 0.4, 0.5, 0.6]\n"),
    )
    .unwrap();
    path
}

fn case_ids(shard_dir: &Path) -> Vec<String> {
    let csv = std::fs::read_to_string(shard_dir.join("results.csv")).unwrap();
    csv.lines().skip(1).map(|l| l[..4].to_string()).collect()
}

/// The Slurm script's body with the array variables set by hand (no sbatch here): task 1 of
/// a 1-based array of 4 runs shard 0.
#[test]
fn slurm_array_script_runs_its_shard() {
    let d = tempfile::tempdir().unwrap();
    let script = std::fs::read_to_string(repo().join("deploy/slurm/campaign.sbatch")).unwrap();
    assert!(
        script.contains("#SBATCH --array=0-3"),
        "array of 4 by default"
    );
    assert!(
        script.contains("SHARDS=\"${SHARDS:-4}\""),
        "SHARDS default matches the array"
    );
    let o = Command::new("sh")
        .arg(repo().join("deploy/slurm/campaign.sbatch"))
        .env("SLURM_ARRAY_TASK_ID", "2")
        .env("SLURM_ARRAY_TASK_MIN", "1")
        .env("SLURM_SUBMIT_DIR", repo())
        .env("SLURM_CPUS_PER_TASK", "1")
        .env("CAMPAIGN", tiny_campaign(d.path()))
        .env("OUT", d.path())
        .env("DCT_BENCH", env!("CARGO_BIN_EXE_dct-bench"))
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{text}");
    assert_eq!(
        case_ids(&d.path().join("shard-1")),
        ["0001"],
        "task 2 of 1..4 is shard 1: {text}"
    );
}

/// The container's entry point on the host, as a pod of an Indexed Job would run it; run twice
/// (a restarted pod) it resumes and computes nothing again.
#[test]
fn entry_point_runs_the_indexed_shard_and_resumes() {
    let d = tempfile::tempdir().unwrap();
    let run = || {
        Command::new("sh")
            .arg(repo().join("deploy/shard-entrypoint.sh"))
            .current_dir(repo())
            .env("JOB_COMPLETION_INDEX", "0")
            .env("SHARDS", "2")
            .env("CAMPAIGN", tiny_campaign(d.path()))
            .env("OUT", d.path())
            .env("DCT_BENCH", env!("CARGO_BIN_EXE_dct-bench"))
            .output()
            .unwrap()
    };
    let o = run();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dir = d.path().join("shard-0");
    assert_eq!(case_ids(&dir), ["0000", "0002", "0004"]);
    assert!(run().status.success());
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(
        info["cases_run"], 0,
        "a restarted pod computes nothing twice"
    );
    let o = Command::new("sh")
        .arg(repo().join("deploy/shard-entrypoint.sh"))
        .env_remove("JOB_COMPLETION_INDEX")
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("DCT_SHARD_INDEX")
        .env("SHARDS", "2")
        .env("CAMPAIGN", "x.toml")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "no index: refused");
}
