# Trains a new model version into the shared volume; the servers pick it up on their next
# reload (every PARGCN_RELOAD_INTERVAL seconds) after it is fully written and verified.
apiVersion: batch/v1
kind: Job
metadata:
  name: pargcn-train
spec:
  backoffLimit: 3
  template:
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        # The model volume is group-writable by this group (the training Job writes to it).
        fsGroup: 65532
      containers:
        - name: train
          # Push the image to your registry and name it here.
          image: registry.example.com/pargcn:0.1.0
          # --resume makes a restarted pod continue where the last epoch ended (and starts a
          # fresh run when the directory has none). The run works under /models/.runs/ (the
          # server skips dot-directories); --publish copies the best checkpoint to
          # pargcn-d2/2 only if it beats the served default on the validation set. Promote it
          # explicitly afterwards: `pargcn model promote pargcn-d2@2 --models /models`.
          args: ["train", "--resume", "--prior=lpsp", "--train=2000", "--valid=100",
                 "--epochs=40", "--out=/models/.runs/pargcn-d2/2",
                 "--publish=/models/pargcn-d2/2", "--quiet"]
          resources:
            requests: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: models, mountPath: /models}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: pargcn-models}
